// OpenCV's StereoSGBM, run so that a request can stop it: the one place Noctua calls it (the
// learned rows' disparity in core/data/disparity.h, the classical rows' in
// core/features/classical_stereo.h).
//
// One SGBM call over a large image runs for seconds and cannot be interrupted, so an image of
// more than `strip_pixels` is computed in horizontal strips, each with enough rows of context
// around it that its rows come out as in one call (MODE_SGBM's five paths all arrive from the
// left, the right or above, so context above matters most), and CheckCancelled("disparity")
// runs between strips (core/util/cancellation.h). Images up to `strip_pixels` take one call,
// exactly as before.
// Thread-safety: reentrant (a StereoSGBM object per call).
#ifndef NOCTUA_CORE_DATA_SGBM_H_
#define NOCTUA_CORE_DATA_SGBM_H_

#include <cstdint>

#include "core/util/status.h"

namespace noctua {

// cv::StereoSGBM::create's parameters, in its order.
struct SgbmParameters {
  int min_disparity = 0;
  int num_disparities = 48;
  int block_size = 5;
  int p1 = 200;
  int p2 = 800;
  int disp12_max_diff = -1;
  int pre_filter_cap = 30;
  int uniqueness_ratio = 20;
  int speckle_window_size = 200;
  int speckle_range = 1;
};

// The parameters of an options struct that names them as SGBM does (data.sgbm's SgbmOptions,
// the classical rows' ClassicalSgbmOptions).
template <typename Options>
SgbmParameters SgbmParametersOf(const Options& o) {
  return {o.min_disparity,   o.num_disparities,  o.block_size,          o.p1,
          o.p2,              o.disp12_max_diff,  o.pre_filter_cap,      o.uniqueness_ratio,
          o.speckle_window_size, o.speckle_range};
}

// 4 Mpx: a strip at the default 48 disparities takes about a second on one core.
inline constexpr int64_t kSgbmStripPixels = int64_t{1} << 22;

// Rows of context a strip computes above and below the rows it keeps.
inline constexpr int kSgbmContextAbove = 128;
int SgbmContextBelow(const SgbmParameters& p);

// SGBM's fixed-point disparity (16 x pixels, -16 x 1 where invalid) of a rectified 8-bit grey
// pair of `width` x `height`, row-major without padding, into `out` (width x height). Returns
// INVALID_ARGUMENT for a non-positive size, INTERNAL for an OpenCV error, or CheckCancelled's
// status between strips.
Status RunSgbm(const uint8_t* left, const uint8_t* right, int width, int height,
               const SgbmParameters& parameters, int16_t* out,
               int64_t strip_pixels = kSgbmStripPixels);

}  // namespace noctua

#endif  // NOCTUA_CORE_DATA_SGBM_H_
