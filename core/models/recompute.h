// Activation recomputation (gradient checkpointing) for the training step's memory
// (docs/performance.md): a region of the network runs forward without keeping its
// intermediate activations; its backward runs the region again, with autograd on, and
// backpropagates through that second run. Memory falls by the region's activations; time
// rises by one extra forward of the region.
//
// What stays exact: the autocast state of the forward is restored for the rerun (it runs on
// the autograd engine's thread, where autocast is off), and `buffers` (batch-norm running
// statistics) are put back after the rerun, so that recomputing does not update them twice.
// Gradients reach `parameters` through the ordinary autograd edges (their hooks fire as
// usual), not by a nested backward.
// Limits: no double backward; `fn` must be deterministic (no dropout; FeatNet has none).
// Thread-safety: as the modules `fn` runs; the region may be backpropagated once.
#ifndef NOCTUA_CORE_MODELS_RECOMPUTE_H_
#define NOCTUA_CORE_MODELS_RECOMPUTE_H_

#include <functional>
#include <vector>

#include <ATen/core/Tensor.h>

namespace noctua {

using RecomputeFn = std::function<std::vector<at::Tensor>(const std::vector<at::Tensor>&)>;

// Returns fn(inputs). When autograd is recording and any input or parameter requires a
// gradient, fn's activations are dropped and recomputed in backward; otherwise this is a
// plain call. `parameters`: every tensor fn uses that needs a gradient and is not in
// `inputs` (a module's parameters()); `buffers`: tensors fn updates in place. fn (and what it
// captures) is kept alive until the backward has run.
std::vector<at::Tensor> Recompute(RecomputeFn fn, const std::vector<at::Tensor>& inputs,
                                  const std::vector<at::Tensor>& parameters,
                                  const std::vector<at::Tensor>& buffers = {});

}  // namespace noctua

#endif  // NOCTUA_CORE_MODELS_RECOMPUTE_H_
