// Moving network parameters, buffers and Adam optimiser state in and out of a Checkpoint.
// Loading is strict: a missing or unexpected tensor, or a shape or dtype mismatch, is an
// INVALID_ARGUMENT naming the tensor, and on any error the module is left unchanged.
// Thread-safety: not synchronised; call while no other thread uses the module/optimiser.
#ifndef NOCTUA_CORE_INFERENCE_MODULE_STATE_H_
#define NOCTUA_CORE_INFERENCE_MODULE_STATE_H_

#include <string>

#include <torch/nn/module.h>
#include <torch/optim/adam.h>

#include "core/inference/checkpoint.h"
#include "core/util/status.h"

namespace noctua {

// Stores every parameter and buffer of `module` as "<prefix>.<name>".
void SaveModuleState(const torch::nn::Module& module, const std::string& prefix,
                     Checkpoint* checkpoint);

// Copies "<prefix>.<name>" tensors into `module` (on whatever device it lives).
Status LoadModuleState(const std::string& prefix, const Checkpoint& checkpoint,
                       torch::nn::Module* module);

// True when the checkpoint holds any tensor under "<prefix>.".
bool HasModuleState(const std::string& prefix, const Checkpoint& checkpoint);

// How many updates `optimizer` has applied to `param` (its state's step count; 0 before the
// first, or for a parameter it does not hold). Restored with the rest by LoadAdamState.
int64_t AdamSteps(const torch::optim::Adam& optimizer, const at::Tensor& param);

// Adam moments and step counts, keyed by the position of each parameter in the optimiser's
// parameter groups ("<prefix>.<group>.<index>.exp_avg", ...).
void SaveAdamState(const torch::optim::Adam& optimizer, const std::string& prefix,
                   Checkpoint* checkpoint);
Status LoadAdamState(const std::string& prefix, const Checkpoint& checkpoint,
                     torch::optim::Adam* optimizer);

}  // namespace noctua

#endif  // NOCTUA_CORE_INFERENCE_MODULE_STATE_H_
