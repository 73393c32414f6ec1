#include "core/features/dense_surf_torch.h"

#include <ATen/ATen.h>
#include <c10/util/Exception.h>
#include <fmt/format.h>

#include <cmath>
#include <string>
#include <vector>

namespace noctua {
namespace {

std::string Shape(const at::Tensor& t) {
  std::string s = "[";
  for (int64_t i = 0; i < t.dim(); ++i) s += (i ? ", " : "") + std::to_string(t.size(i));
  return s + "]";
}

Status CheckImage(const at::Tensor& image) {
  if (!image.defined()) return InvalidArgumentError("dense surf: undefined tensor");
  if (image.dim() != 4 || (image.size(1) != 1 && image.size(1) != 3) || image.size(2) < 1 ||
      image.size(3) < 1) {
    return InvalidArgumentError(
        fmt::format("dense surf: image {} must be (N, 1 or 3, H, W)", Shape(image)));
  }
  if (!at::isFloatingType(image.scalar_type())) {
    return InvalidArgumentError("dense surf: image must be a floating tensor");
  }
  return Status::Ok();
}

at::Tensor Grey(const at::Tensor& image) {
  if (image.size(1) == 1) return image;
  const at::Tensor w =
      at::tensor(std::vector<double>{0.299, 0.587, 0.114}, image.options()).view({1, 3, 1, 1});
  return (image * w).sum(1, /*keepdim=*/true);
}

// rows [y0, y0 + h), cols [x0, x0 + w) of an (N, C, H, W) tensor.
at::Tensor Crop(const at::Tensor& t, int64_t y0, int64_t x0, int64_t h, int64_t w) {
  return t.narrow(2, y0, h).narrow(3, x0, w);
}

at::Tensor DetectorMap(const at::Tensor& grey, const DenseSurfOptions& options) {
  const int64_t H = grey.size(2);
  const int64_t W = grey.size(3);
  int max_size = 0;
  for (int size : options.detector_sizes) max_size = std::max(max_size, size);
  const int64_t P = (max_size - 1) / 2;
  const at::Tensor padded = at::replication_pad2d(grey, {P, P, P, P});
  std::vector<at::Tensor> maps;
  for (int size : options.detector_sizes) {
    const int64_t l0 = size / 3;  // lobe length (odd)
    const int64_t tall = 2 * l0 - 1;
    // Box means with the box centred on each padded pixel: pooling output (i, j) is the box
    // whose centre is (i + (kh - 1) / 2, j + (kw - 1) / 2); a lobe centred at image pixel
    // (y + dy, x + dx) is output (y + P + dy - (kh - 1) / 2, x + P + dx - (kw - 1) / 2).
    const auto lobe = [&](const at::Tensor& means, int64_t kh, int64_t kw, int64_t dy, int64_t dx) {
      return Crop(means, P + dy - (kh - 1) / 2, P + dx - (kw - 1) / 2, H, W);
    };
    // Box means are separable: vertical 1-D means first (shared), then horizontal ones.
    const at::Tensor v_tall = at::avg_pool2d(padded, {tall, 1}, {1, 1});
    const at::Tensor v_l0 = at::avg_pool2d(padded, {l0, 1}, {1, 1});
    const at::Tensor bx = at::avg_pool2d(v_tall, {1, l0}, {1, 1});  // tall x l0 boxes
    const at::Tensor by = at::avg_pool2d(v_l0, {1, tall}, {1, 1});  // l0 x tall boxes
    const at::Tensor sq = at::avg_pool2d(v_l0, {1, l0}, {1, 1});    // l0 x l0 boxes
    const at::Tensor dxx =
        lobe(bx, tall, l0, 0, -l0) - 2 * lobe(bx, tall, l0, 0, 0) + lobe(bx, tall, l0, 0, l0);
    const at::Tensor dyy =
        lobe(by, l0, tall, -l0, 0) - 2 * lobe(by, l0, tall, 0, 0) + lobe(by, l0, tall, l0, 0);
    const int64_t a = (l0 + 1) / 2;  // Dxy square centres sit at (+-a, +-a)
    const at::Tensor dxy = lobe(sq, l0, l0, -a, -a) - lobe(sq, l0, l0, -a, a) -
                           lobe(sq, l0, l0, a, -a) + lobe(sq, l0, l0, a, a);
    maps.push_back(dxx * dyy - 0.81 * dxy * dxy);
  }
  return at::cat(maps, 1);
}

at::Tensor DescriptorMap(const at::Tensor& grey, const DenseSurfOptions& options) {
  const int64_t s = options.descriptor_scale;  // even
  const int64_t N = grey.size(0);
  const int64_t H = grey.size(2);
  const int64_t W = grey.size(3);
  // Samples reach 9.5 s from the centre and wavelets s further: pad 10.5 s, then every
  // convolution and shift is 'valid' and the output lands exactly on the image grid.
  const int64_t P = 21 * s / 2;
  const at::Tensor padded = at::replication_pad2d(grey, {P, P, P, P});

  // Haar wavelets of side 2 s centred on a pixel centre: the half-box edges fall on pixel
  // centres, so the exact area integrals weigh the edge pixels by 1/2 (see ComputeHaarResponse).
  const int64_t K = 2 * s + 1;
  const at::TensorOptions cpu = at::TensorOptions().dtype(at::kDouble);
  at::Tensor haar = at::zeros({2, 1, K, K}, cpu);
  {
    auto h = haar.accessor<double, 4>();
    const double inv_half_area = 1.0 / (2.0 * s * s);
    for (int64_t r = 0; r < K; ++r) {
      const double row_w = (r == 0 || r == K - 1) ? 0.5 : 1.0;
      for (int64_t c = 0; c < K; ++c) {
        const int64_t off = c - s;
        const double mag = (c == 0 || c == K - 1) ? 0.5 : 1.0;
        const double sign = off > 0 ? 1.0 : (off < 0 ? -1.0 : 0.0);
        h[0][0][r][c] = row_w * sign * mag * inv_half_area;  // dx: right minus left
        h[1][0][c][r] = row_w * sign * mag * inv_half_area;  // dy: bottom minus top
      }
    }
  }
  const at::Tensor d = at::conv2d(padded, haar.to(grey.options()));  // (N, 2, H', W')
  const at::Tensor base = at::cat({d, d.abs()}, 1);                  // dx, dy, |dx|, |dy|

  // Separable Gaussian weights: tap k of sub-region block j (k / 5 = j) sits at offset
  // (k - 9.5) s from the centre. The sub-region sums are shifted, weighted sums ("shifted
  // pooling"): first along x for the four column blocks, then along y for the four row blocks.
  // Index q of the Haar map holds the wavelet centred on image coordinate q - 9.5 s (padding
  // 10.5 s less the half side s), so the tap at offset (k - 9.5) s of output pixel x is index
  // x + k s.
  const double sigma = 3.3 * s;
  std::vector<double> g(20);
  for (int k = 0; k < 20; ++k) {
    const double u = (k - 9.5) * s;
    g[static_cast<size_t>(k)] = std::exp(-u * u / (2 * sigma * sigma));
  }
  std::vector<at::Tensor> columns;  // block j: (N, 4 c, H + 19 s, W)
  for (int j = 0; j < 4; ++j) {
    at::Tensor sum;
    for (int k = 5 * j; k < 5 * j + 5; ++k) {
      const at::Tensor tap = base.narrow(3, k * s, W) * g[static_cast<size_t>(k)];
      sum = sum.defined() ? sum + tap : tap;
    }
    columns.push_back(sum);
  }
  const at::Tensor h1 = at::stack(columns, 1);  // (N, 4 j, 4 c, H + 19 s, W)
  std::vector<at::Tensor> rows;                 // block i: (N, 4 j, 4 c, H, W)
  for (int i = 0; i < 4; ++i) {
    at::Tensor sum;
    for (int l = 5 * i; l < 5 * i + 5; ++l) {
      const at::Tensor tap = h1.narrow(3, l * s, H) * g[static_cast<size_t>(l)];
      sum = sum.defined() ? sum + tap : tap;
    }
    rows.push_back(sum);
  }
  // (N, 4 i, 4 j, 4 c, H, W): channel 4 (4 i + j) + c, the classical layout.
  at::Tensor desc = at::stack(rows, 1).reshape({N, 64, H, W});
  if (options.normalize_descriptor) {
    const double eps2 = options.normalize_eps * options.normalize_eps;
    desc = desc / (desc.pow(2).sum(1, /*keepdim=*/true) + eps2).sqrt();
  }
  return desc;
}

}  // namespace

StatusOr<at::Tensor> DenseSurfGrey(const at::Tensor& image) {
  NOCTUA_RETURN_IF_ERROR(CheckImage(image));
  try {
    return Grey(image);
  } catch (const c10::Error& e) {
    return InternalError(std::string("dense surf: ") + e.what_without_backtrace());
  }
}

StatusOr<at::Tensor> DenseSurfDetectorMap(const at::Tensor& image,
                                          const DenseSurfOptions& options) {
  NOCTUA_RETURN_IF_ERROR(options.Validate());
  NOCTUA_RETURN_IF_ERROR(CheckImage(image));
  try {
    return DetectorMap(Grey(image), options);
  } catch (const c10::Error& e) {
    return InternalError(std::string("dense surf detector: ") + e.what_without_backtrace());
  }
}

StatusOr<at::Tensor> DenseSurfDescriptorMap(const at::Tensor& image,
                                            const DenseSurfOptions& options) {
  NOCTUA_RETURN_IF_ERROR(options.Validate());
  NOCTUA_RETURN_IF_ERROR(CheckImage(image));
  try {
    return DescriptorMap(Grey(image), options);
  } catch (const c10::Error& e) {
    return InternalError(std::string("dense surf descriptor: ") + e.what_without_backtrace());
  }
}

StatusOr<DenseSurfLoss> DenseSurfL1Loss(const at::Tensor& a, const at::Tensor& b,
                                        const DenseSurfOptions& options) {
  NOCTUA_RETURN_IF_ERROR(options.Validate());
  NOCTUA_RETURN_IF_ERROR(CheckImage(a));
  NOCTUA_RETURN_IF_ERROR(CheckImage(b));
  if (a.size(0) != b.size(0) || a.size(2) != b.size(2) || a.size(3) != b.size(3)) {
    return InvalidArgumentError(
        fmt::format("dense surf loss: images {} and {} differ in size", Shape(a), Shape(b)));
  }
  try {
    const at::Tensor ga = Grey(a);
    const at::Tensor gb = Grey(b).to(ga.scalar_type());
    DenseSurfLoss loss;
    loss.detector =
        options.detector_gain * (DetectorMap(ga, options) - DetectorMap(gb, options)).abs().mean();
    loss.descriptor = (DescriptorMap(ga, options) - DescriptorMap(gb, options)).abs().mean();
    loss.total =
        options.detector_weight * loss.detector + options.descriptor_weight * loss.descriptor;
    return loss;
  } catch (const c10::Error& e) {
    return InternalError(std::string("dense surf loss: ") + e.what_without_backtrace());
  }
}

}  // namespace noctua
