#include "core/models/feature_ops.h"

#include <ATen/ATen.h>

namespace noctua {

at::Tensor CellSoftmaxKeypoints(const at::Tensor& detector, int64_t cell) {
  const int64_t B = detector.size(0), H = detector.size(2), W = detector.size(3);
  const int64_t hc = H / cell, wc = W / cell;
  // (B, 1, H, W) -> (B, hc, cell, wc, cell) -> (B, hc, wc, cell, cell) -> (B, N, cell^2)
  at::Tensor windows = detector.reshape({B, hc, cell, wc, cell})
                           .permute({0, 1, 3, 2, 4})
                           .reshape({B, hc * wc, cell * cell});
  at::Tensor p = at::softmax(windows, -1);
  const at::TensorOptions opt = detector.options().requires_grad(false);
  at::Tensor local = at::arange(cell * cell, opt);
  at::Tensor du = at::remainder(local, static_cast<double>(cell));  // column inside the cell
  at::Tensor dv = at::floor(local / static_cast<double>(cell));     // row inside the cell
  at::Tensor cy = at::arange(hc, opt).view({hc, 1}).expand({hc, wc}).reshape({hc * wc});
  at::Tensor cx = at::arange(wc, opt).view({1, wc}).expand({hc, wc}).reshape({hc * wc});
  at::Tensor u = at::matmul(p, du) + cx * static_cast<double>(cell);  // (B, N)
  at::Tensor v = at::matmul(p, dv) + cy * static_cast<double>(cell);
  return at::stack({u, v}, -1);
}

namespace {
// (B, N, 2) pixel coordinates -> (B, 1, N, 2) grid_sample coordinates for align_corners true.
at::Tensor ToGrid(const at::Tensor& points, int64_t height, int64_t width) {
  at::Tensor u = points.select(-1, 0) * (2.0 / static_cast<double>(width - 1)) - 1.0;
  at::Tensor v = points.select(-1, 1) * (2.0 / static_cast<double>(height - 1)) - 1.0;
  return at::stack({u, v}, -1).unsqueeze(1);
}
}  // namespace

at::Tensor SampleBilinear(const at::Tensor& map, const at::Tensor& points) {
  at::Tensor grid = ToGrid(points.to(map.scalar_type()), map.size(2), map.size(3));
  // interpolation 0 = bilinear, padding 1 = border.
  at::Tensor s = at::grid_sampler(map, grid, 0, 1, /*align_corners=*/true);  // (B, C, 1, N)
  return s.squeeze(2).transpose(1, 2);
}

at::Tensor SampleNearest(const at::Tensor& map, const at::Tensor& points) {
  const int64_t B = map.size(0), C = map.size(1), H = map.size(2), W = map.size(3);
  const int64_t N = points.size(1);
  at::Tensor p = points.detach();
  at::Tensor u = at::round(p.select(-1, 0)).clamp(0, W - 1).to(at::kLong);
  at::Tensor v = at::round(p.select(-1, 1)).clamp(0, H - 1).to(at::kLong);
  at::Tensor index = (v * W + u).unsqueeze(1).expand({B, C, N});  // (B, C, N)
  return map.reshape({B, C, H * W}).gather(2, index).transpose(1, 2);
}

at::Tensor NormaliseDescriptors(const at::Tensor& x, int64_t dim, double eps) {
  at::Tensor mean = x.mean(dim, /*keepdim=*/true);
  at::Tensor centred = x - mean;
  at::Tensor var = centred.pow(2).mean(dim, /*keepdim=*/true);
  return centred / (var + eps).sqrt();
}

at::Tensor ZnccNormalised(const at::Tensor& a, const at::Tensor& b) {
  return (a * b).sum(-1) / static_cast<double>(a.size(-1));
}

at::Tensor PixelCoordinates(int64_t height, int64_t width, const at::TensorOptions& options) {
  at::Tensor j = at::arange(height * width, options.dtype(at::kLong));
  at::Tensor u = at::remainder(j, width).to(options.dtype());
  at::Tensor v = at::div(j, width, "floor").to(options.dtype());
  return at::stack({u, v}, -1);
}

}  // namespace noctua
