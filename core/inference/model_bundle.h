// ModelBundle: the networks one method of the registry trains and runs (TransNet, a
// colourspace transform, FeatNet, the fixed loss network), created from the config, moved to
// a device, and saved to / restored from checkpoints under fixed prefixes ("transnet",
// "colourspace", "featnet"). The loss network is fixed (ImageNet VGG16 or the recorded random
// fallback) and never checkpointed.
//
// ForwardPair runs the part every method shares: the image transform (TransNet on the target
// only; a colourspace transform on both images), then FeatNet on both.
// Thread-safety: not synchronised; one thread trains or runs a bundle at a time.
#ifndef NOCTUA_CORE_INFERENCE_MODEL_BUNDLE_H_
#define NOCTUA_CORE_INFERENCE_MODEL_BUNDLE_H_

#include <string>
#include <vector>

#include <ATen/core/Tensor.h>

#include "core/inference/checkpoint.h"
#include "core/models/colourspace.h"
#include "core/models/featnet.h"
#include "core/models/method_registry.h"
#include "core/models/perceptual_loss.h"
#include "core/models/transnet.h"
#include "core/models/vgg16.h"
#include "core/util/status.h"

namespace noctua {

struct NoctuaConfig;

struct ModelBundle {
  Method method = Method::kFeatNet;
  TransNet transnet{nullptr};          // methods whose transform is TransNet
  Colourspace colourspace{nullptr};    // sumlog, sumlog-e, mlp-e
  FeatNet featnet{nullptr};            // methods with FeatNet features
  LossNetwork loss_network{nullptr};   // only when built for training with perceptual losses
  Vgg16WeightsInfo vgg;                // which VGG16 weights initialised the networks
  at::Device device = at::kCPU;

  const MethodInfo& info() const { return GetMethodInfo(method); }
  void SetTraining(bool training);
  // The parameters a stage optimises (its transform and/or FeatNet).
  std::vector<at::Tensor> StageParameters(const TrainingStage& stage) const;
};

// Builds the networks `method` uses, initialised from `seed` (and the VGG16 weights of
// config.models.vgg), on `device`. With for_training, also the loss network when any stage
// of the method uses perceptual losses.
StatusOr<ModelBundle> CreateModelBundle(Method method, const NoctuaConfig& config,
                                        const at::Device& device, bool for_training,
                                        uint64_t seed);

// Stores every network of the bundle (not the loss network) in `checkpoint`.
void SaveBundle(const ModelBundle& bundle, Checkpoint* checkpoint);
// Restores every network of the bundle from `checkpoint`; INVALID_ARGUMENT naming the missing
// or mismatched tensor. A FeatNet-only checkpoint ("featnet" method) fills the FeatNet of any
// bundle that has one, which is how the transnet and colourspace rows get their pretrained
// FeatNet; use LoadPretrainedFeatNet for that case.
Status LoadBundle(const Checkpoint& checkpoint, ModelBundle* bundle);
Status LoadPretrainedFeatNet(const std::string& path, ModelBundle* bundle);

// `config` with the fields that define what a checkpoint's networks compute taken from the
// config it was trained with (CheckpointMeta::config_json): models.transnet_output,
// models.featnet_score, models.descriptor_norm, models.decoder_norm and
// train.match_temperature. Networks built
// and matched with other values than they were trained with give silently wrong poses.
// A checkpoint written before models.descriptor_norm or models.decoder_norm existed was
// trained with "none" and "batch".
// A checkpoint without a config keeps `config`'s values. INVALID_ARGUMENT for a config that
// does not parse.
StatusOr<NoctuaConfig> ConfigForCheckpoint(const Checkpoint& checkpoint,
                                           const NoctuaConfig& config);

struct PairForward {
  at::Tensor transformed;  // TransNet output of the target (B, 3, H, W), if any
  GreyPair grey;           // colourspace outputs, if any
  at::Tensor source_input, target_input;  // what entered FeatNet (or SURF)
  FeatNetOutput source, target;           // undefined tensors without FeatNet
};

// source, target: (B, 3, H, W) RGB in [0, 1] on the bundle's device. Without run_features,
// FeatNet is skipped (perceptual-only training needs just the transform).
StatusOr<PairForward> ForwardPair(ModelBundle& bundle, const at::Tensor& source,
                                  const at::Tensor& target, bool run_features = true);

}  // namespace noctua

#endif  // NOCTUA_CORE_INFERENCE_MODEL_BUNDLE_H_
