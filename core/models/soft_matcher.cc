#include "core/models/soft_matcher.h"

#include <limits>

#include <ATen/ATen.h>
#include <fmt/format.h>
#include <torch/csrc/autograd/custom_function.h>

#include "core/models/feature_ops.h"
#include "core/models/tensor_checks.h"

namespace noctua {
namespace {

using torch::autograd::AutogradContext;
using torch::autograd::variable_list;

constexpr double kNormEps = 1e-10;  // as NormaliseDescriptors' default

// One chunk of target pixels [start, start + len): normalised descriptors (B, C, len) and
// their standard deviations (B, 1, len).
struct NormalisedChunk {
  at::Tensor y, sigma;
};
NormalisedChunk NormaliseChunk(const at::Tensor& target, int64_t start, int64_t len) {
  at::Tensor x = target.narrow(2, start, len);
  at::Tensor centred = x - x.mean(1, /*keepdim=*/true);
  at::Tensor sigma = (centred.pow(2).mean(1, /*keepdim=*/true) + kNormEps).sqrt();
  return {centred / sigma, sigma};
}

// (len,) u and v of the pixels [start, start + len) of an image `width` wide.
std::pair<at::Tensor, at::Tensor> ChunkCoordinates(int64_t start, int64_t len, int64_t width,
                                                   const at::TensorOptions& opt) {
  at::Tensor j = at::arange(start, start + len, opt.dtype(at::kLong));
  at::Tensor u = at::remainder(j, width).to(opt.dtype());
  at::Tensor v = at::div(j, width, "floor").to(opt.dtype());
  return {u, v};
}

// Forward: online softmax over chunks. Backward: recomputes each chunk's probabilities
// from the saved log-sum-exp, p_j = exp(tau S_j - lse), and uses
//   dq/dlogit_j = p_j (c_j - q)  =>  dL/dS_j = tau p_j (g . (c_j - q)),
// then back through S = src . y / C and the per-pixel normalisation
//   dL/dx = (dL/dy - mean(dL/dy) - y mean(y dL/dy)) / sigma.
class ChunkedSoftArgmaxFn : public torch::autograd::Function<ChunkedSoftArgmaxFn> {
 public:
  static variable_list forward(AutogradContext* ctx, at::Tensor src, at::Tensor target,
                               int64_t width, double tau, int64_t chunk) {
    const int64_t B = src.size(0), N = src.size(1), C = src.size(2), M = target.size(2);
    const at::TensorOptions opt = src.options();
    at::Tensor run_max = at::full({B, N}, -std::numeric_limits<double>::infinity(), opt);
    at::Tensor run_sum = at::zeros({B, N}, opt);
    at::Tensor run_u = at::zeros({B, N}, opt);
    at::Tensor run_v = at::zeros({B, N}, opt);
    for (int64_t s = 0; s < M; s += chunk) {
      const int64_t len = std::min(chunk, M - s);
      NormalisedChunk c = NormaliseChunk(target, s, len);
      at::Tensor logits = at::bmm(src, c.y).mul_(tau / static_cast<double>(C));  // (B, N, len)
      at::Tensor new_max = at::maximum(run_max, std::get<0>(logits.max(2)));
      at::Tensor scale = (run_max - new_max).exp_();
      at::Tensor p = logits.sub_(new_max.unsqueeze(2)).exp_();
      auto [u, v] = ChunkCoordinates(s, len, width, opt);
      run_sum = run_sum * scale + p.sum(2);
      run_u = run_u * scale + at::matmul(p, u);
      run_v = run_v * scale + at::matmul(p, v);
      run_max = new_max;
    }
    at::Tensor q = at::stack({run_u / run_sum, run_v / run_sum}, -1);  // (B, N, 2)
    at::Tensor lse = run_max + run_sum.log();
    ctx->save_for_backward({src, target, q, lse});
    ctx->saved_data["width"] = width;
    ctx->saved_data["tau"] = tau;
    ctx->saved_data["chunk"] = chunk;
    ctx->saved_data["need_src"] = src.requires_grad();
    ctx->saved_data["need_target"] = target.requires_grad();
    return {q, lse};
  }

  static variable_list backward(AutogradContext* ctx, variable_list grad_outputs) {
    variable_list saved = ctx->get_saved_variables();
    const at::Tensor& src = saved[0];
    const at::Tensor& target = saved[1];
    const at::Tensor& q = saved[2];
    const at::Tensor& lse = saved[3];
    const int64_t width = ctx->saved_data["width"].toInt();
    const double tau = ctx->saved_data["tau"].toDouble();
    const int64_t chunk = ctx->saved_data["chunk"].toInt();
    const bool need_src = ctx->saved_data["need_src"].toBool();
    const bool need_target = ctx->saved_data["need_target"].toBool();
    const int64_t C = src.size(2), M = target.size(2);

    at::Tensor g = grad_outputs[0];
    if (!g.defined()) g = at::zeros_like(q);
    // d lse / d logit_j = p_j: the normaliser's gradient adds g_lse to every g . (c_j - q).
    at::Tensor g_lse = grad_outputs.size() > 1 && grad_outputs[1].defined()
                           ? grad_outputs[1]
                           : at::zeros_like(lse);
    at::Tensor gu = g.select(-1, 0), gv = g.select(-1, 1);  // (B, N)
    at::Tensor gq = (g * q).sum(-1) - g_lse;                 // g . q - g_lse
    at::Tensor grad_src = need_src ? at::zeros_like(src) : at::Tensor();
    at::Tensor grad_target = need_target ? at::zeros_like(target) : at::Tensor();
    const double tau_c = tau / static_cast<double>(C);
    for (int64_t s = 0; s < M; s += chunk) {
      const int64_t len = std::min(chunk, M - s);
      NormalisedChunk c = NormaliseChunk(target, s, len);
      at::Tensor p = at::bmm(src, c.y).mul_(tau_c).sub_(lse.unsqueeze(2)).exp_();  // (B, N, len)
      auto [u, v] = ChunkCoordinates(s, len, width, src.options());
      // G = tau / C * p * (g . (c_j - q) + g_lse) = dL / d(src . y)
      at::Tensor gdot = gu.unsqueeze(2) * u + gv.unsqueeze(2) * v;
      gdot.sub_(gq.unsqueeze(2));
      at::Tensor G = p.mul_(gdot).mul_(tau_c);
      gdot = at::Tensor();
      if (need_src) grad_src.add_(at::bmm(G, c.y.transpose(1, 2)));
      if (need_target) {
        at::Tensor gy = at::bmm(src.transpose(1, 2), G);  // (B, C, len)
        at::Tensor gx = gy - gy.mean(1, true) - c.y * (gy * c.y).mean(1, true);
        grad_target.narrow(2, s, len).copy_(gx / c.sigma);
      }
    }
    return {grad_src, grad_target, at::Tensor(), at::Tensor(), at::Tensor()};
  }
};

Status CheckMatcherInputs(const at::Tensor& src, const at::Tensor& target) {
  NOCTUA_RETURN_IF_ERROR(CheckShape(src, "source descriptors", {-1, -1, -1}));
  NOCTUA_RETURN_IF_ERROR(CheckFloating(src, "source descriptors"));
  NOCTUA_RETURN_IF_ERROR(
      CheckShape(target, "target descriptors", {src.size(0), src.size(2), -1, -1}));
  if (target.scalar_type() != src.scalar_type() || target.device() != src.device()) {
    return InvalidArgumentError("matcher: descriptors must share dtype and device");
  }
  if (src.size(1) < 1 || target.size(2) < 2 || target.size(3) < 2) {
    return InvalidArgumentError("matcher: need >= 1 keypoint and a target of >= 2 x 2 pixels");
  }
  return Status::Ok();
}

at::Tensor Flat(const at::Tensor& target) {
  return target.reshape({target.size(0), target.size(1), target.size(2) * target.size(3)});
}

}  // namespace

StatusOr<at::Tensor> DenseZncc(const at::Tensor& src_descriptors,
                               const at::Tensor& target_descriptors) {
  NOCTUA_RETURN_IF_ERROR(CheckMatcherInputs(src_descriptors, target_descriptors));
  return CatchTorchErrors("dense zncc", [&]() -> StatusOr<at::Tensor> {
    at::Tensor y = NormaliseDescriptors(Flat(target_descriptors), 1, kNormEps);
    return at::bmm(src_descriptors, y) / static_cast<double>(src_descriptors.size(2));
  });
}

StatusOr<at::Tensor> SoftArgmaxNaive(const at::Tensor& src_descriptors,
                                     const at::Tensor& target_descriptors, double temperature) {
  NOCTUA_ASSIGN_OR_RETURN(at::Tensor zncc, DenseZncc(src_descriptors, target_descriptors));
  return CatchTorchErrors("soft arg-max", [&]() -> StatusOr<at::Tensor> {
    at::Tensor p = at::softmax(zncc * temperature, 2);  // (B, N, M)
    at::Tensor coords = PixelCoordinates(target_descriptors.size(2), target_descriptors.size(3),
                                         src_descriptors.options().requires_grad(false));
    return at::matmul(p, coords);  // (B, N, 2)
  });
}

StatusOr<at::Tensor> SoftArgmaxChunked(const at::Tensor& src_descriptors,
                                       const at::Tensor& target_descriptors, double temperature,
                                       int64_t chunk_pixels) {
  NOCTUA_RETURN_IF_ERROR(CheckMatcherInputs(src_descriptors, target_descriptors));
  if (chunk_pixels < 1) return InvalidArgumentError("soft arg-max: chunk_pixels must be >= 1");
  return CatchTorchErrors("chunked soft arg-max", [&]() -> StatusOr<at::Tensor> {
    return ChunkedSoftArgmaxFn::apply(src_descriptors, Flat(target_descriptors),
                                      target_descriptors.size(3), temperature, chunk_pixels)[0];
  });
}

StatusOr<SoftArgmax> SoftArgmaxWithNormaliser(const at::Tensor& src_descriptors,
                                              const at::Tensor& target_descriptors,
                                              double temperature, int64_t chunk_pixels) {
  NOCTUA_RETURN_IF_ERROR(CheckMatcherInputs(src_descriptors, target_descriptors));
  if (chunk_pixels > 0) {
    return CatchTorchErrors("chunked soft arg-max", [&]() -> StatusOr<SoftArgmax> {
      variable_list r = ChunkedSoftArgmaxFn::apply(src_descriptors, Flat(target_descriptors),
                                                   target_descriptors.size(3), temperature,
                                                   chunk_pixels);
      return SoftArgmax{r[0], r[1]};
    });
  }
  NOCTUA_ASSIGN_OR_RETURN(at::Tensor zncc, DenseZncc(src_descriptors, target_descriptors));
  return CatchTorchErrors("soft arg-max", [&]() -> StatusOr<SoftArgmax> {
    at::Tensor logits = zncc * temperature;
    at::Tensor p = at::softmax(logits, 2);
    at::Tensor coords = PixelCoordinates(target_descriptors.size(2), target_descriptors.size(3),
                                         src_descriptors.options().requires_grad(false));
    return SoftArgmax{at::matmul(p, coords), at::logsumexp(logits, 2)};
  });
}

StatusOr<at::Tensor> MatchLogProbability(const at::Tensor& src, const at::Tensor& target,
                                         const at::Tensor& log_normaliser,
                                         const at::Tensor& points, double temperature) {
  NOCTUA_RETURN_IF_ERROR(CheckMatcherInputs(src, target));
  const int64_t B = src.size(0), N = src.size(1), C = src.size(2);
  const int64_t H = target.size(2), W = target.size(3);
  NOCTUA_RETURN_IF_ERROR(CheckShape(points, "match points", {B, N, 2}));
  NOCTUA_RETURN_IF_ERROR(CheckShape(log_normaliser, "log normaliser", {B, N}));
  return CatchTorchErrors("match log-probability", [&]() -> StatusOr<at::Tensor> {
    at::Tensor p = points.detach().to(src.scalar_type());
    at::Tensor u = p.select(-1, 0).clamp(0, W - 1), v = p.select(-1, 1).clamp(0, H - 1);
    at::Tensor u0 = at::floor(u).clamp_max(W - 2), v0 = at::floor(v).clamp_max(H - 2);
    at::Tensor a = u - u0, b = v - v0;  // in [0, 1]
    at::Tensor base = (v0 * W + u0).to(at::kLong);                       // (B, N)
    at::Tensor idx = at::stack({base, base + 1, base + W, base + W + 1}, -1);  // (B, N, 4)
    at::Tensor bw = at::stack({(1 - a) * (1 - b), a * (1 - b), (1 - a) * b, a * b}, -1);
    // The 4 target descriptors, normalised per pixel as the matcher normalises them.
    at::Tensor flat = Flat(target);                                        // (B, C, M)
    at::Tensor t = flat.gather(2, idx.reshape({B, 1, N * 4}).expand({B, C, N * 4}))
                       .reshape({B, C, N, 4})
                       .permute({0, 2, 3, 1});                             // (B, N, 4, C)
    t = NormaliseDescriptors(t, -1, kNormEps);
    at::Tensor logits = (src.unsqueeze(2) * t).sum(-1) * (temperature / static_cast<double>(C));
    return at::logsumexp(logits + at::log(bw.clamp_min(1e-12)), -1) - log_normaliser;
  });
}

StatusOr<SoftMatches> MatchDense(const at::Tensor& src_descriptors, const at::Tensor& src_scores,
                                 const at::Tensor& target_descriptors,
                                 const at::Tensor& target_scores, const MatcherOptions& options) {
  NOCTUA_RETURN_IF_ERROR(CheckMatcherInputs(src_descriptors, target_descriptors));
  const int64_t B = src_descriptors.size(0), N = src_descriptors.size(1);
  NOCTUA_RETURN_IF_ERROR(CheckShape(src_scores, "source scores", {B, N}));
  NOCTUA_RETURN_IF_ERROR(CheckShape(target_scores, "target scores",
                                    {B, 1, target_descriptors.size(2), target_descriptors.size(3)}));
  if (!(options.temperature > 0)) return InvalidArgumentError("matcher: temperature must be > 0");
  NOCTUA_ASSIGN_OR_RETURN(SoftArgmax q,
                          SoftArgmaxWithNormaliser(src_descriptors, target_descriptors,
                                                   options.temperature, options.chunk_pixels));
  return CatchTorchErrors("match dense", [&]() -> StatusOr<SoftMatches> {
    SoftMatches m;
    m.target_points = q.points;
    m.log_normaliser = q.log_normaliser;
    m.target_descriptors =
        NormaliseDescriptors(SampleBilinear(target_descriptors, m.target_points), -1, kNormEps);
    m.target_scores = SampleBilinear(target_scores, m.target_points).squeeze(-1);
    m.zncc = ZnccNormalised(src_descriptors, m.target_descriptors);
    m.weights = 0.5 * (m.zncc + 1.0) * src_scores * m.target_scores;
    return m;
  });
}

}  // namespace noctua
