// The dense soft matcher (docs/models.md, Dense soft matcher and weights; paper eq.
// kp_matching): every source keypoint descriptor is compared (ZNCC) with the normalised dense
// descriptor of every target pixel; a softmax with temperature tau over the M = H W target
// pixels weighs the pixel coordinates into one soft arg-max match. The target descriptor and
// score at the match come from bilinear sampling, and the match weight is
// w = 0.5 (ZNCC(d_s, d_t_hat) + 1) s_s s_t_hat.
//
// Memory: the full score matrix is B x N x H W (768 x 196,608 floats = 0.6 GB per pair at
// 512 x 384, twice that with autograd). SoftArgmaxChunked never holds more than one
// B x N x chunk block: its forward keeps an online softmax (running max, running sum, running
// coordinate sums) over chunks of target pixels, normalising each chunk's descriptors on the
// fly, and its backward recomputes each chunk from the saved log-sum-exp. Peak extra memory
// is about 3 B N chunk floats in both passes. SoftArgmaxNaive materialises everything and
// uses plain autograd; the tests check the two agree in values and gradients.
// Thread-safety: pure functions.
#ifndef NOCTUA_CORE_MODELS_SOFT_MATCHER_H_
#define NOCTUA_CORE_MODELS_SOFT_MATCHER_H_

#include <cstdint>

#include <ATen/core/Tensor.h>

#include "core/util/status.h"

namespace noctua {

struct MatcherOptions {
  double temperature = 100.0;    // tau (public: (ZNCC + 1) / 0.01)
  int64_t chunk_pixels = 8192;   // target pixels per chunk; 0: SoftArgmaxNaive
};

// ZNCC of every source keypoint with every target pixel: src_descriptors (B, N, C) already
// normalised, target_descriptors (B, C, H, W) raw -> (B, N, H W). Materialises the matrix.
StatusOr<at::Tensor> DenseZncc(const at::Tensor& src_descriptors,
                               const at::Tensor& target_descriptors);

// Soft arg-max target coordinates (B, N, 2) (u, v) of softmax(tau * ZNCC) over all target
// pixels. Inputs as DenseZncc. Differentiable in both descriptor tensors.
StatusOr<at::Tensor> SoftArgmaxNaive(const at::Tensor& src_descriptors,
                                     const at::Tensor& target_descriptors, double temperature);
StatusOr<at::Tensor> SoftArgmaxChunked(const at::Tensor& src_descriptors,
                                       const at::Tensor& target_descriptors, double temperature,
                                       int64_t chunk_pixels);

// The soft arg-max with the log of its softmax's normaliser, log sum_j exp(tau ZNCC_ij)
// (B, N), both differentiable: chunked when chunk_pixels > 0, naive otherwise.
struct SoftArgmax {
  at::Tensor points;          // (B, N, 2)
  at::Tensor log_normaliser;  // (B, N)
};
StatusOr<SoftArgmax> SoftArgmaxWithNormaliser(const at::Tensor& src_descriptors,
                                              const at::Tensor& target_descriptors,
                                              double temperature, int64_t chunk_pixels);

// log p_i(x_i): the log-probability the matcher's softmax gives to target point x_i (B, N, 2)
// (u, v) for source keypoint i, interpolated bilinearly over the 4 pixels around x_i
// (log sum_k b_k exp(tau ZNCC(i, k)) - log_normaliser_i), clamped into the image.
// Differentiable in both descriptor tensors and the normaliser, not in `points`. Its negative
// at the true correspondence is the matching loss (models.match_loss, pair_pipeline.h).
StatusOr<at::Tensor> MatchLogProbability(const at::Tensor& src_descriptors,
                                         const at::Tensor& target_descriptors,
                                         const at::Tensor& log_normaliser,
                                         const at::Tensor& points, double temperature);

struct SoftMatches {
  at::Tensor target_points;        // (B, N, 2) soft arg-max (u, v) in the target image
  at::Tensor target_descriptors;   // (B, N, C) sampled there and normalised
  at::Tensor target_scores;        // (B, N) sampled there
  at::Tensor zncc;                 // (B, N) ZNCC(d_s, d_t_hat) in [-1, 1]
  at::Tensor weights;              // (B, N) 0.5 (zncc + 1) s_s s_t_hat
  at::Tensor log_normaliser;       // (B, N) log sum_j exp(tau ZNCC_ij) (SoftArgmax)
};

// src_descriptors (B, N, C) normalised, src_scores (B, N), target_descriptors (B, C, H, W)
// raw dense, target_scores (B, 1, H, W). INVALID_ARGUMENT for mismatched shapes.
StatusOr<SoftMatches> MatchDense(const at::Tensor& src_descriptors, const at::Tensor& src_scores,
                                 const at::Tensor& target_descriptors,
                                 const at::Tensor& target_scores, const MatcherOptions& options);

}  // namespace noctua

#endif  // NOCTUA_CORE_MODELS_SOFT_MATCHER_H_
