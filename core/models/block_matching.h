// Dense stereo disparity by block matching, written in vectorised ATen operations so that it runs
// on whatever device its tensors live on (CPU or CUDA), with a fixed number of kernels and no
// per-pixel or per-disparity loops: a replacement for OpenCV StereoSGBM (core/data/disparity.h)
// where the pair is already on a GPU.
//
// The matcher, for a rectified pair (left pixel x matches right pixel x - d):
//   1. prefilter: horizontal Sobel of each image (replicated borders), rounded to an integer
//      and clipped to [-pre_filter_cap, pre_filter_cap], as StereoBM / StereoSGBM prefilter;
//      insensitive to a brightness offset between the two cameras;
//   2. cost: C(x, y, d) = sum over the block_size x block_size window around (x, y) of
//      |L(x', y') - R(x' - d, y')|, for every d in [min_disparity, min_disparity +
//      num_disparities - 1] at once. Window rows outside the image add nothing; window columns
//      outside it repeat the border column. A disparity is allowed at x only if x - d is
//      inside the image (the window centre has a match);
//   3. the allowed disparity of least cost (ties: the larger disparity), refined to sub-pixel
//      by the equiangular fit through the costs at d - 1, d and d + 1 (the vertex of two lines
//      of opposite slopes; not at the ends of the range), the model of a SAD cost;
//   4. invalid (min_value) where the window has no texture (mean |prefiltered L| over the
//      window < texture_threshold), where the best cost does not beat every cost outside
//      d +- 1 by uniqueness_ratio percent (OpenCV's rule), or where the left-right check fails:
//      the right image's best disparity at x - d (from the same costs, C(x_r + d', y, d') over
//      d') differs from d by more than lr_max_diff;
//   5. a speckle filter that needs no connected components: invalid where fewer than
//      min_support of the other pixels of the support_window x support_window window around it
//      are valid with an integer disparity within 1 of its own. Wrong matches in dark, noisy
//      regions come in blobs about a block wide with unrelated disparities; SGBM removes them
//      with its speckle filter (speckle_window_size 200), which has no fixed-kernel form.
// The costs are integers (the prefilter rounds) summed exactly in int32, so the integer
// disparities and the validity mask do not depend on the device or the order of summation.
//
// Memory: two int32 volumes of B x num_disparities x (H + block_size) x (W + num_disparities +
// block_size) at the peak (about 45 MB each at 512 x 384 with 48 disparities), then one of
// B x (num_disparities + 2) x (H + support_window) x (W + support_window).
// Thread-safety: BlockMatchDisparity is reentrant (pure function of its arguments).
#ifndef NOCTUA_CORE_MODELS_BLOCK_MATCHING_H_
#define NOCTUA_CORE_MODELS_BLOCK_MATCHING_H_

#include <ATen/core/Tensor.h>

#include "core/util/status.h"

namespace noctua {

struct BlockMatchingOptions {
  int min_disparity = 0;
  int num_disparities = 48;      // search range, as data.sgbm (docs/data.md, Disparity)
  int block_size = 9;            // odd: the window of the SAD cost
  int pre_filter_cap = 31;       // Sobel-x clipped to +-cap (1..63), in grey levels
  double uniqueness_ratio = 15;  // percent, 0..100: best * 100 <= other * (100 - ratio)
  int lr_max_diff = 1;           // left-right consistency in pixels; < 0 disables
  double texture_threshold = 2;  // window mean of |clipped Sobel-x| below this: invalid
  int support_window = 15;       // odd, pixels; 0 disables the neighbourhood support check
  double min_support = 0.2;      // fraction of the window's other pixels, 0..1
  double min_value = 1e-4;       // invalid pixels get this (as ComputeDisparity), and
                                 // estimates below it are clamped up to it
  bool check_finite = true;      // reject NaN / infinite pixels (one device synchronisation)

  // INVALID_ARGUMENT naming the field.
  Status Validate() const;
  int max_disparity() const { return min_disparity + num_disparities - 1; }
};

// Disparity of the left image of rectified pairs.
// left, right: (B, 1, H, W) or (B, H, W) grey images, any floating dtype, on one device, values
// on the 8-bit scale [0, 255] (pre_filter_cap and texture_threshold are in its units).
// Returns (B, H, W) float32 disparities in pixels on the same device; invalid pixels hold
// options.min_value.
// INVALID_ARGUMENT for invalid options, shapes that differ or are not (B, [1,] H, W) with
// B, H, W >= 1, a non-floating dtype, tensors on different devices, an image not wider than the
// largest |disparity| searched, and (with check_finite) NaN or infinite pixels (the error names
// the image). Without check_finite, disparities near non-finite pixels are unspecified.
// RESOURCE_EXHAUSTED when the cost volume does not fit; INTERNAL for other torch errors.
StatusOr<at::Tensor> BlockMatchDisparity(const at::Tensor& left, const at::Tensor& right,
                                         const BlockMatchingOptions& options);

}  // namespace noctua

#endif  // NOCTUA_CORE_MODELS_BLOCK_MATCHING_H_
