// The stereo pipeline of the sparse-feature rows (classical SURF, SIFT, ORB and the pretrained
// XFeat): keypoints and descriptors of the left image, SGBM disparity sampled at each keypoint
// (nearest pixel) and back-projected, descriptor matching, RANSAC over the matched 3D points
// with unit weights. A row differs from another only in its SparseFeatures front end.
// Thread-safety: as Localizer; a SparseFeatures must allow concurrent calls.
#ifndef NOCTUA_CORE_LOCALIZE_SPARSE_LOCALIZER_H_
#define NOCTUA_CORE_LOCALIZE_SPARSE_LOCALIZER_H_

#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include <opencv2/core/mat.hpp>

#include "core/features/classical_localizer.h"
#include "core/features/feature_matching.h"
#include "core/features/feature_options.h"
#include "core/localize/localizer.h"

namespace noctua {

class SparseFeatures {
 public:
  virtual ~SparseFeatures() = default;
  // The method's registry name ("sift", "xfeat", ...).
  virtual std::string_view name() const = 0;
  // Keypoints and descriptors of a left image (8-bit, grey or RGB).
  virtual StatusOr<ClassicalFeatures> Extract(const cv::Mat& left) const = 0;
  // Matches of source rows (FeatureMatch::query) to target rows (FeatureMatch::train).
  virtual StatusOr<std::vector<FeatureMatch>> Match(const ClassicalFeatures& source,
                                                    const ClassicalFeatures& target) const = 0;
};

// `model_version` is what Localizer::model_version() reports ("sift@builtin", ...).
// INVALID_ARGUMENT for invalid SGBM options (the depth range is checked with each frame's
// calibration).
StatusOr<std::unique_ptr<Localizer>> CreateSparseLocalizer(
    std::unique_ptr<const SparseFeatures> features, const ClassicalSgbmOptions& sgbm,
    double min_depth, double max_depth, std::string model_version);

}  // namespace noctua

#endif  // NOCTUA_CORE_LOCALIZE_SPARSE_LOCALIZER_H_
