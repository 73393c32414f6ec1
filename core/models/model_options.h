// The "models" config section: the choices the paper leaves open for the networks, blocks and
// losses of core/models (docs/models.md records each one and why). Torch-free, so the config
// tree and command-line tools can include it.
//
// Loss weights, learning rate, matcher temperature and the ground-truth outlier tolerance live
// in the "train" section (core/train/train_options.h); this section holds architecture and
// loss-form choices only.
// Thread-safety: value types.
#ifndef NOCTUA_CORE_MODELS_MODEL_OPTIONS_H_
#define NOCTUA_CORE_MODELS_MODEL_OPTIONS_H_

#include <cstdint>
#include <string>

#include "core/util/fields.h"
#include "core/util/status.h"

namespace noctua {

// How TransNet's last layer (no activation; docs/models.md, TransNet) is brought into [0, 1].
enum class TransNetOutput {
  kSigmoid,  // squash: out = sigmoid(conv); gradients everywhere (default)
  kClamp,    // clamp to [0, 1]; zero gradient outside the range
};

// How FeatNet's score decoder output becomes a score in [0, 1] (docs/models.md, FeatNet).
enum class ScoreActivation {
  kSigmoid,       // public code (default)
  kImageSoftmax,  // softmax over all H W pixels divided by its maximum (the paper's wording)
};

// How FeatNet's dense descriptor map is normalised before matching (docs/models.md). Each
// descriptor is then normalised over its 960 channels either way, so that a dot product / 960
// is the ZNCC.
enum class DescriptorNorm {
  // Each channel standardised over the image's pixels first (zero mean, unit RMS; an instance
  // norm without affine). Default: without it, the channels' common offsets make every pixel
  // alike (a random-initialised encoder: ZNCC 0.98 - 0.99 everywhere, so the tau = 100 softmax
  // is nearly uniform and the soft arg-max lands near the image centre).
  kImage,
  kNone,  // per descriptor only (public code)
};

// The normalisation inside FeatNet's decoder blocks (conv, norm, ReLU).
enum class DecoderNorm {
  // Instance norm with affine parameters (default): every image is normalised by its own
  // statistics in training and at inference alike. Batch norm normalises a training batch by
  // its statistics and an image at inference by running averages: with the small batches
  // and short runs these machines afford, keypoints and scores at inference then differ from
  // the ones training shaped (measured, docs/training.md).
  kInstance,
  kBatch,  // batch norm (the paper and the public code)
};

// The choices that define what a FeatNet computes (a checkpoint's networks need the same).
struct FeatNetOptions {
  ScoreActivation score = ScoreActivation::kSigmoid;
  DescriptorNorm descriptors = DescriptorNorm::kImage;
  DecoderNorm decoder_norm = DecoderNorm::kInstance;
};

// How the keypoint and pose losses reduce over points and matrix entries.
enum class LossReduction {
  kMean,  // public code: mean squared error over the entries (default)
  kSum,   // the paper's equations: sums of squared norms
};

// Where the keypoint loss measures a match's error (docs/models.md, Stereo, pose and losses).
enum class KeypointLoss {
  // Pixels: |proj(T_ts p_s) - (u_t, v_t)|^2 in the target image (default). The soft match
  // (u_t, v_t) is what the matcher controls; the error in metres is dominated by stereo
  // depth noise, which grows as z^2 / (fu b) and which no network output can reduce.
  kReprojection,
  k3d,  // |T_ts p_s - p_t|^2 in metres (the paper's equation)
};

// Which matches the keypoint loss supervises.
enum class KeypointSupervision {
  // Every match whose true correspondence can be checked (default): the source keypoint has
  // depth, and T_ts p_s lands in front of the target camera, inside its image, where the
  // target's own disparity agrees with it (not occluded). The error is robust (Huber at
  // train.outlier_tolerance pixels), so that a wrong match is pulled toward the truth with a
  // bounded force. Restricting the loss to the inliers instead only polishes matches that are
  // already right: from a random initialisation about a quarter are, and training then makes
  // the others no better (measured, docs/training.md).
  kVisible,
  kInliers,  // the ground-truth inliers only (the paper's keypoint loss)
};

// Ground-truth outlier rejection for training (docs/models.md, Stereo, pose and losses).
enum class OutlierCheck {
  kStereo,  // stereo reprojection error (u, v, d) in pixels: depth-aware (default)
  kPlanar,  // x-y error in the vehicle frame (public default, tolerance 3.0 m)
  k3d,      // 3D Euclidean error in the target camera frame (public 4.0 m)
  k2d,      // reprojection error in the target image (public 50 px)
};

StatusOr<TransNetOutput> ParseTransNetOutput(std::string_view s);
StatusOr<ScoreActivation> ParseScoreActivation(std::string_view s);
StatusOr<DescriptorNorm> ParseDescriptorNorm(std::string_view s);
StatusOr<DecoderNorm> ParseDecoderNorm(std::string_view s);
StatusOr<LossReduction> ParseLossReduction(std::string_view s);
StatusOr<KeypointLoss> ParseKeypointLoss(std::string_view s);
StatusOr<KeypointSupervision> ParseKeypointSupervision(std::string_view s);
StatusOr<OutlierCheck> ParseOutlierCheck(std::string_view s);
std::string_view TransNetOutputName(TransNetOutput v);
std::string_view ScoreActivationName(ScoreActivation v);
std::string_view DescriptorNormName(DescriptorNorm v);
std::string_view DecoderNormName(DecoderNorm v);
std::string_view LossReductionName(LossReduction v);
std::string_view KeypointLossName(KeypointLoss v);
std::string_view KeypointSupervisionName(KeypointSupervision v);
std::string_view OutlierCheckName(OutlierCheck v);

struct Vgg16Options {
  // A file written by tools/convert_vgg16.py. Empty: the fallback of docs/models.md, VGG16
  // weights (random loss network from `fallback_seed`, standard FeatNet encoder
  // initialisation).
  std::string weights;
  int64_t fallback_seed = 16;  // recorded in every results table that uses the fallback
  void VisitFields(FieldVisitor& v);
};

struct ModelOptions {
  std::string transnet_output = "sigmoid";  // TransNetOutput
  std::string featnet_score = "sigmoid";    // ScoreActivation
  std::string descriptor_norm = "image";    // DescriptorNorm
  std::string decoder_norm = "instance";    // DecoderNorm
  // Style loss: sum over layers of ||(G_hat - G_s) / (H W C)||_F ^ style_power. 1 is the
  // paper's eq. style_loss as written; 2 is Johnson et al.'s squared Frobenius norm.
  int style_power = 1;
  std::string loss_reduction = "mean";  // LossReduction
  std::string keypoint_loss = "reprojection";  // KeypointLoss
  std::string keypoint_supervision = "visible";  // KeypointSupervision
  // OutlierCheck; the tolerance is train.outlier_tolerance, in the check's unit.
  std::string outlier_check = "stereo";
  // Target pixels per chunk of the dense soft matcher (bounds its memory, forward and
  // backward, to about 3 * B * N * chunk floats); 0 materialises the whole N x H W matrix.
  int64_t matcher_chunk_pixels = 8192;
  // Activation recomputation in FeatNet's backward (core/models/recompute.h): "none";
  // "decoders" (both decoders' activations are recomputed, not kept); "all" (the decoders,
  // and within their blocks the FeatNet encoder and the loss network, keeping only the taps).
  std::string recompute = "none";
  Vgg16Options vgg;

  // INVALID_ARGUMENT naming the field ("models.style_power: ...").
  Status Validate() const;
  void VisitFields(FieldVisitor& v);

  // The enums, parsed (call after Validate() succeeded; invalid strings give the default).
  TransNetOutput TransNetOutputMode() const;
  ScoreActivation FeatNetScore() const;
  DescriptorNorm Descriptors() const;
  DecoderNorm DecoderNormalisation() const;
  FeatNetOptions FeatNet() const;  // the three above
  LossReduction Reduction() const;
  KeypointLoss KeypointError() const;
  KeypointSupervision KeypointMatches() const;
  OutlierCheck Outliers() const;
  bool RecomputeDecoders() const { return recompute == "decoders" || recompute == "all"; }
  bool RecomputeBlocks() const { return recompute == "all"; }
};

// Learned localization at inference (noctua-localizer, noctua localize / eval): where a
// frame's disparity comes from, the networks' precision, and what a prepared map keyframe
// keeps so that each live frame matched against it runs the networks on the live image only.
struct InferenceOptions {
  // "sgbm": OpenCV StereoSGBM on the CPU (data.sgbm, as in training); "block-matching":
  // core/models/block_matching.h in tensor ops on the model's device (the GPU when serving
  // on one), with data.sgbm's search range and the fields below.
  std::string disparity = "sgbm";
  int block_size = 9;           // block matching: window side (odd)
  int uniqueness_ratio = 15;    // block matching: percent margin of the best cost
  int lr_max_diff = 1;          // block matching: left-right check in pixels (< 0: off)
  // "float32", or "bf16": CUDA autocast over TransNet and FeatNet's convolutions (their heads,
  // matching, geometry and RANSAC stay float32, as for train.precision).
  std::string precision = "float32";
  // A prepared source frame keeps its FeatNet keypoints, descriptors and scores (methods whose
  // source features do not depend on the target: every FeatNet row but SumLog-E and MLP-E).
  bool cache_source_features = true;
  // LocalizePair: concurrent requests are matched as one network batch of up to this many
  // pairs (core/localize/match_batcher.h); 1 matches each request on its own.
  int batch_max = 1;
  // How long a batch that is not full waits for more requests, microseconds. 0: it takes
  // what is queued when the device is free, so a lone request waits for nothing.
  int batch_wait_us = 0;
  // What each soft match weighs in RANSAC (its sampling pool, the weighted SVD fits and the
  // Gauss-Newton refinement): "scores", the paper's 0.5 (ZNCC + 1) x source score x target
  // score; "zncc", 0.5 (ZNCC + 1) alone; "uniform", 1 for every match with depth at both
  // ends. Training's pose loss always uses the paper's weights.
  std::string match_weights = "scores";

  Status Validate() const;  // INVALID_ARGUMENT naming the field ("inference.disparity: ...")
  void VisitFields(FieldVisitor& v);
  bool BlockMatching() const { return disparity == "block-matching"; }
  bool Bf16() const { return precision == "bf16"; }
};

}  // namespace noctua

#endif  // NOCTUA_CORE_MODELS_MODEL_OPTIONS_H_
