// VGG16 `features` (no batch norm) with torchvision's layer numbering (docs/models.md, VGG16):
// the fixed loss network of TransNet and the FeatNet encoder are both this module.
//
//   block 1: [0:4)   conv 0, relu, conv 2, relu          -> relu1_2   (64 ch, 1/1)
//   block 2: [4:9)   pool, conv 5, relu, conv 7, relu    -> relu2_2   (128 ch, 1/2)
//   block 3: [9:16)  pool, conv 10, 12, 14 (+ relus)     -> relu3_3   (256 ch, 1/4)
//   block 4: [16:23) pool, conv 17, 19, 21 (+ relus)     -> relu4_3   (512 ch, 1/8)
//   block 5: [23:30) pool, conv 24, 26, 28 (+ relus)     -> relu5_3   (512 ch, 1/16)
// Convolutions are registered under their torchvision index ("0", "2", ... "28"), so
// parameter names read "0.weight" and, inside a parent registering this as "features",
// "features.0.weight" exactly as in torchvision's state dict. pool5 (index 30) is not included.
//
// Weights come from a tensor file written by tools/convert_vgg16.py (names
// "features.<index>.weight" / ".bias", float32, torchvision shapes). Without one, the fallback
// of docs/models.md (VGG16 weights) applies: see ResolveVgg16Weights.
// Thread-safety: a module is not safe for concurrent forward passes that record gradients;
// the free functions are pure unless they say otherwise.
#ifndef NOCTUA_CORE_MODELS_VGG16_H_
#define NOCTUA_CORE_MODELS_VGG16_H_

#include <cstdint>
#include <string>
#include <vector>

#include <ATen/core/Tensor.h>
#include <torch/nn/module.h>
#include <torch/nn/modules/conv.h>
#include <torch/nn/pimpl.h>

#include "core/models/model_options.h"
#include "core/models/tensor_file.h"
#include "core/util/status.h"

namespace noctua {

// The block outputs (after the ReLU). Blocks the module does not hold stay undefined.
struct Vgg16Taps {
  at::Tensor relu1_2, relu2_2, relu3_3, relu4_3, relu5_3;
};

class Vgg16FeaturesImpl : public torch::nn::Module {
 public:
  // num_blocks: 4 (up to relu4_3: the loss network) or 5 (up to relu5_3: the FeatNet
  // encoder). Initialised like torchvision's vgg16(weights=None): Kaiming-normal (fan_out,
  // ReLU) weights from torch's global generator, zero biases.
  explicit Vgg16FeaturesImpl(int num_blocks = 5);

  // x: (B, 3, H, W), H and W multiples of 2^(num_blocks - 1). No input normalisation here.
  Vgg16Taps forward(const at::Tensor& x);

  // While recording gradients, keep only each block's output (the taps) and recompute the
  // convolutions inside a block in backward (core/models/recompute.h).
  void set_recompute_blocks(bool on) { recompute_blocks_ = on; }

  int num_blocks() const { return num_blocks_; }
  // The torchvision indices of the convolutions held (10 or 13 of them).
  const std::vector<int>& conv_indices() const { return indices_; }
  torch::nn::Conv2d conv(int torchvision_index) const;

 private:
  int num_blocks_;
  std::vector<int> indices_;
  std::vector<torch::nn::Conv2d> convs_;  // parallel to indices_
  bool recompute_blocks_ = false;
};
TORCH_MODULE(Vgg16Features);

// Fills every convolution `net` holds from `weights` ("features.<i>.weight"/".bias"; other
// names are ignored). INVALID_ARGUMENT naming the tensor for a missing tensor or a shape
// mismatch; `net` is unchanged on error. Values are converted to the parameters' dtype and
// device.
Status CopyVgg16Weights(const NamedTensors& weights, Vgg16FeaturesImpl* net);

// Overwrites `net` with the fallback loss network of docs/models.md, VGG16 weights:
// Kaiming-normal (fan_in, ReLU) weights drawn in index order from a CPU generator seeded with
// `seed`, zero biases. fan_in keeps activations near unit scale through the 10 convolutions, so
// random features carry texture statistics at every tap. Deterministic for a seed.
void InitVgg16Random(Vgg16FeaturesImpl* net, uint64_t seed);

// torchvision's standard VGG initialisation (Kaiming-normal fan_out, zero biases) from a CPU
// generator seeded with `seed`: the FeatNet encoder's start without ImageNet weights.
void InitVgg16Standard(Vgg16FeaturesImpl* net, uint64_t seed);

// Which weights the networks got, for logs and results tables.
struct Vgg16WeightsInfo {
  bool from_file = false;  // true: loaded from `path` (ImageNet weights, normally)
  std::string path;
  int64_t fallback_seed = 0;
  // "file <path>" or "random fallback (seed N)".
  std::string Describe() const;
};

// The VGG16 weights the options name, read once: with options.weights set, the file's
// tensors (errors name the file; a missing file is NOT_FOUND, never a silent fallback);
// without it, an empty set and, once per process, a clear warning that the fallback is in
// use. Thread-safe.
struct ResolvedVgg16Weights {
  Vgg16WeightsInfo info;
  NamedTensors tensors;  // empty for the fallback
};
StatusOr<ResolvedVgg16Weights> ResolveVgg16Weights(const Vgg16Options& options);

}  // namespace noctua

#endif  // NOCTUA_CORE_MODELS_VGG16_H_
