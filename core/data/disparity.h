// Stereo disparity with OpenCV StereoSGBM at the public code's parameters (docs/data.md,
// Disparity), a disk cache keyed by image content and parameters, and the comparison of a
// disparity map against rendered ground-truth depth.
// Thread-safety: ComputeDisparity and CompareDisparity are reentrant. A DisparityCache may be
// shared by threads (Get is const; concurrent writers of one entry both write the same bytes
// through a temporary file and a rename).
#ifndef NOCTUA_CORE_DATA_DISPARITY_H_
#define NOCTUA_CORE_DATA_DISPARITY_H_

#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "core/data/data_options.h"
#include "core/data/image.h"
#include "core/util/status.h"

namespace noctua {

// Disparity (pixels, left image) of a rectified pair: both images to grey (ToGrey), StereoSGBM,
// the fixed-point result / 16, values below options.min_value (SGBM's invalid -1 included)
// clamped to min_value. INVALID_ARGUMENT when the images differ in size; INTERNAL for an
// OpenCV error.
StatusOr<FloatImage> ComputeDisparity(const Image& left, const Image& right,
                                      const SgbmOptions& options);

class DisparityCache {
 public:
  // `directory` is created if needed. An empty directory disables caching (Get computes).
  static StatusOr<DisparityCache> Open(const std::string& directory, const SgbmOptions& options);

  // The cached disparity of the pair, or computed, stored and returned. `hit` (optional) says
  // which. A damaged cache entry is recomputed and replaced (with a warning).
  StatusOr<FloatImage> Get(const Image& left, const Image& right, bool* hit = nullptr) const;

  // SHA-256 hex over the parameters (SgbmOptions::Key), both images' sizes and pixels.
  std::string Key(const Image& left, const Image& right) const;
  // <directory>/<first two hex digits>/<key>.pfm
  std::string PathForKey(const std::string& key) const;
  const std::string& directory() const { return directory_; }
  const SgbmOptions& options() const { return options_; }

 private:
  DisparityCache(std::string directory, const SgbmOptions& options)
      : directory_(std::move(directory)), options_(options) {}
  std::string directory_;
  SgbmOptions options_;
};

// Disparity error statistics over pixels whose true depth is usable (finite, within
// [min_depth, max_depth]) and whose true disparity fu * b / z lies in SGBM's search range
// [min_disparity, min_disparity + num_disparities - 1].
struct DisparityErrorStats {
  int64_t pixels = 0;        // all pixels compared
  int64_t truth_pixels = 0;  // usable truth in range
  int64_t valid_pixels = 0;  // of those, with an SGBM estimate (> min_value)
  double sum_abs = 0;        // over valid pixels
  double sum_signed = 0;     // of estimate - truth
  double sum_sq = 0;
  int64_t over_1px = 0;           // |error| > 1 px
  int64_t over_3px = 0;           // |error| > 3 px
  std::vector<float> abs_errors;  // for medians (only when collected)

  void Add(const DisparityErrorStats& other);
  double density() const { return truth_pixels ? double(valid_pixels) / truth_pixels : 0; }
  double mean_abs() const { return valid_pixels ? sum_abs / valid_pixels : 0; }
  double bias() const { return valid_pixels ? sum_signed / valid_pixels : 0; }  // mean signed
  double rms() const { return valid_pixels ? std::sqrt(sum_sq / valid_pixels) : 0; }
  double fraction_over_1px() const { return valid_pixels ? double(over_1px) / valid_pixels : 0; }
  double fraction_over_3px() const { return valid_pixels ? double(over_3px) / valid_pixels : 0; }
  double median_abs() const;  // 0 without collected errors
};

// Compares `disparity` with the disparity of `depth` (z, metres) under focal length fu and
// baseline b. INVALID_ARGUMENT when sizes differ.
StatusOr<DisparityErrorStats> CompareDisparity(const FloatImage& disparity, const FloatImage& depth,
                                               double fu, double baseline,
                                               const SgbmOptions& options, double min_depth = 0.1,
                                               double max_depth = 400.0,
                                               bool collect_errors = true);

}  // namespace noctua

#endif  // NOCTUA_CORE_DATA_DISPARITY_H_
