// Tensor operations shared by FeatNet and the matcher: cell-wise spatial-softmax keypoints,
// bilinear and nearest sampling at sub-pixel points, and descriptor normalisation.
//
// Pixel coordinates follow core/geometry/stereo_camera.h: (u, v) = (column, row) with (0, 0) at
// the centre of the top-left pixel, so pixel (r, c) has u = c, v = r. Point tensors are
// (B, N, 2) holding (u, v).
// Thread-safety: pure functions.
#ifndef NOCTUA_CORE_MODELS_FEATURE_OPS_H_
#define NOCTUA_CORE_MODELS_FEATURE_OPS_H_

#include <ATen/core/Tensor.h>

namespace noctua {

inline constexpr int64_t kCellSize = 16;  // FeatNet keypoint cells (docs/models.md, FeatNet)

// detector (B, 1, H, W) logits, H and W multiples of `cell` -> (B, N, 2) keypoints, one per
// non-overlapping cell x cell window, in row-major cell order (N = H W / cell^2): the
// softmax-weighted mean pixel coordinate of the window (sub-pixel; always inside the cell).
at::Tensor CellSoftmaxKeypoints(const at::Tensor& detector, int64_t cell = kCellSize);

// map (B, C, H, W), points (B, N, 2) -> (B, N, C): bilinear interpolation between pixel
// centres (grid_sample, align_corners true, border padding). Differentiable in both.
at::Tensor SampleBilinear(const at::Tensor& map, const at::Tensor& points);

// map (B, C, H, W), points (B, N, 2) -> (B, N, C): the value of the nearest pixel (u, v
// rounded, clamped to the image), as the public code samples disparity. Not differentiable in
// the points.
at::Tensor SampleNearest(const at::Tensor& map, const at::Tensor& points);

// Zero mean, unit (population) standard deviation over `dim`, so that for two normalised
// vectors a, b of length C, (a . b) / C is their ZNCC. eps is added to the variance.
at::Tensor NormaliseDescriptors(const at::Tensor& x, int64_t dim, double eps = 1e-10);

// ZNCC of normalised descriptors along the last dimension: (a * b).sum(-1) / C.
at::Tensor ZnccNormalised(const at::Tensor& a, const at::Tensor& b);

// (H W, 2) float coordinates (u, v) of every pixel in row-major order (index j = v W + u).
at::Tensor PixelCoordinates(int64_t height, int64_t width, const at::TensorOptions& options);

}  // namespace noctua

#endif  // NOCTUA_CORE_MODELS_FEATURE_OPS_H_
