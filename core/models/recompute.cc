#include "core/models/recompute.h"

#include <memory>
#include <utility>

#include <ATen/ATen.h>
#include <torch/csrc/autograd/autograd.h>
#include <torch/csrc/autograd/custom_function.h>
#include <c10/core/GradMode.h>

#include "core/models/autocast.h"

namespace noctua {
namespace {

using torch::autograd::AutogradContext;
using torch::autograd::variable_list;

// What the backward needs besides the saved inputs. Held by the autograd node (through a
// capsule in the context), so it lives exactly as long as the graph.
struct RegionState : torch::CustomClassHolder {
  RecomputeFn fn;
  size_t num_inputs = 0;  // the first num_inputs tensors of the Function's list; then parameters
  std::vector<at::Tensor> parameters;
  std::vector<at::Tensor> buffers;
  bool autocast = false;
};

class RecomputeFunction : public torch::autograd::Function<RecomputeFunction> {
 public:
  // `tensors`: the region's inputs, then its parameters (listed so that the node has edges to
  // them and returns their gradients).
  static variable_list forward(AutogradContext* ctx, c10::intrusive_ptr<RegionState> state,
                               at::TensorList tensors) {
    std::vector<at::Tensor> inputs(tensors.begin(), tensors.begin() + state->num_inputs);
    state->autocast = AutocastEnabled();
    std::vector<at::Tensor> outputs = state->fn(inputs);
    ctx->save_for_backward(inputs);
    ctx->saved_data["state"] = c10::IValue::make_capsule(state);
    // Integer outputs (indices) carry no gradient (one call: each call replaces the set).
    variable_list integral;
    for (const at::Tensor& o : outputs) {
      if (!at::isFloatingType(o.scalar_type())) integral.push_back(o);
    }
    if (!integral.empty()) ctx->mark_non_differentiable(integral);
    return outputs;
  }

  static variable_list backward(AutogradContext* ctx, variable_list grad_outputs) {
    auto* state = static_cast<RegionState*>(ctx->saved_data["state"].toCapsule().get());
    const variable_list saved = ctx->get_saved_variables();
    std::vector<at::Tensor> inputs;
    inputs.reserve(saved.size());
    for (const at::Tensor& x : saved) {
      inputs.push_back(x.detach().requires_grad_(x.requires_grad()));
    }
    // The rerun must not move the running statistics a second time: they are put back once
    // its graph has been differentiated (batch norm's backward checks their versions).
    std::vector<at::Tensor> kept;
    kept.reserve(state->buffers.size());
    for (const at::Tensor& b : state->buffers) kept.push_back(b.clone());
    std::vector<at::Tensor> outputs;
    {
      c10::AutoGradMode grad_on(true);
      AutocastScope autocast(state->autocast);
      outputs = state->fn(inputs);
    }
    // Differentiate the rerun's outputs that received a gradient, with respect to every input
    // and parameter that wants one.
    std::vector<at::Tensor> roots, root_grads, wrt;
    for (size_t i = 0; i < outputs.size() && i < grad_outputs.size(); ++i) {
      if (grad_outputs[i].defined() && outputs[i].requires_grad()) {
        roots.push_back(outputs[i]);
        root_grads.push_back(grad_outputs[i]);
      }
    }
    std::vector<int64_t> slot;  // wrt[k] is tensor slot[k] of the Function's list
    for (size_t i = 0; i < inputs.size(); ++i) {
      if (inputs[i].requires_grad()) {
        wrt.push_back(inputs[i]);
        slot.push_back(static_cast<int64_t>(i));
      }
    }
    const std::vector<at::Tensor>& params = state->parameters;
    for (size_t i = 0; i < params.size(); ++i) {
      if (params[i].requires_grad()) {
        wrt.push_back(params[i]);
        slot.push_back(static_cast<int64_t>(inputs.size() + i));
      }
    }
    // One gradient per argument of forward: the state (none), then each tensor.
    variable_list result(1 + inputs.size() + params.size());
    if (!roots.empty() && !wrt.empty()) {
      variable_list g = torch::autograd::grad(roots, wrt, root_grads, /*retain_graph=*/false,
                                              /*create_graph=*/false, /*allow_unused=*/true);
      for (size_t k = 0; k < g.size(); ++k) result[1 + slot[k]] = g[k];
    }
    outputs.clear();
    {
      c10::NoGradGuard no_grad;
      for (size_t i = 0; i < kept.size(); ++i) state->buffers[i].copy_(kept[i]);
    }
    return result;
  }
};

}  // namespace

std::vector<at::Tensor> Recompute(RecomputeFn fn, const std::vector<at::Tensor>& inputs,
                                  const std::vector<at::Tensor>& parameters,
                                  const std::vector<at::Tensor>& buffers) {
  bool wants_grad = false;
  if (c10::GradMode::is_enabled()) {
    for (const at::Tensor& t : inputs) wants_grad = wants_grad || t.requires_grad();
    for (const at::Tensor& t : parameters) wants_grad = wants_grad || t.requires_grad();
  }
  if (!wants_grad) return fn(inputs);
  auto state = c10::make_intrusive<RegionState>();
  state->fn = std::move(fn);
  state->num_inputs = inputs.size();
  state->parameters = parameters;
  state->buffers = buffers;
  std::vector<at::Tensor> tensors = inputs;
  tensors.insert(tensors.end(), parameters.begin(), parameters.end());
  return RecomputeFunction::apply(std::move(state), at::TensorList(tensors));
}

}  // namespace noctua
