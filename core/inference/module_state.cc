#include "core/inference/module_state.h"

#include <set>
#include <sstream>
#include <type_traits>
#include <vector>

#include <ATen/ATen.h>
#include <fmt/format.h>
#include <torch/csrc/autograd/grad_mode.h>

namespace noctua {
namespace {

std::string Join(const std::string& prefix, const std::string& name) {
  return prefix.empty() ? name : prefix + "." + name;
}

std::string ShapeString(at::IntArrayRef s) {
  std::string out = "[";
  for (size_t i = 0; i < s.size(); ++i) out += (i ? ", " : "") + std::to_string(s[i]);
  return out + "]";
}

// Every parameter and buffer with its full checkpoint name.
std::vector<std::pair<std::string, at::Tensor>> NamedState(const torch::nn::Module& m,
                                                           const std::string& prefix) {
  std::vector<std::pair<std::string, at::Tensor>> out;
  for (const auto& p : m.named_parameters(/*recurse=*/true)) out.emplace_back(Join(prefix, p.key()), p.value());
  for (const auto& b : m.named_buffers(/*recurse=*/true)) out.emplace_back(Join(prefix, b.key()), b.value());
  return out;
}

// The optimiser state map is keyed by the parameter's TensorImpl: as a pointer string in
// libtorch 1.13, as the pointer itself in later versions. Build whichever key the map uses.
template <typename Map>
typename Map::key_type StateKey(const Map&, const at::Tensor& param) {
  using Key = typename Map::key_type;
  if constexpr (std::is_same_v<Key, std::string>) {
    std::ostringstream os;
    os << param.unsafeGetTensorImpl();  // the format libtorch itself uses
    return os.str();
  } else {
    return static_cast<Key>(param.unsafeGetTensorImpl());
  }
}

}  // namespace

void SaveModuleState(const torch::nn::Module& module, const std::string& prefix,
                     Checkpoint* checkpoint) {
  for (const auto& [name, t] : NamedState(module, prefix)) {
    checkpoint->tensors[name] = t.detach().to(at::kCPU).clone();
  }
}

bool HasModuleState(const std::string& prefix, const Checkpoint& checkpoint) {
  const std::string p = prefix + ".";
  auto it = checkpoint.tensors.lower_bound(p);
  return it != checkpoint.tensors.end() && it->first.compare(0, p.size(), p) == 0;
}

Status LoadModuleState(const std::string& prefix, const Checkpoint& checkpoint,
                       torch::nn::Module* module) {
  const auto state = NamedState(*module, prefix);
  std::set<std::string> expected;
  // Check everything before copying anything, so an error leaves the module unchanged.
  for (const auto& [name, t] : state) {
    expected.insert(name);
    auto it = checkpoint.tensors.find(name);
    if (it == checkpoint.tensors.end()) {
      return InvalidArgumentError(fmt::format("checkpoint lacks tensor {}", name));
    }
    if (!it->second.sizes().equals(t.sizes())) {
      return InvalidArgumentError(fmt::format("checkpoint tensor {} has shape {}, model wants {}",
                                              name, ShapeString(it->second.sizes()),
                                              ShapeString(t.sizes())));
    }
    if (it->second.scalar_type() != t.scalar_type() &&
        !(at::isFloatingType(it->second.scalar_type()) && at::isFloatingType(t.scalar_type()))) {
      return InvalidArgumentError(fmt::format("checkpoint tensor {} has dtype {}, model wants {}",
                                              name, c10::toString(it->second.scalar_type()),
                                              c10::toString(t.scalar_type())));
    }
  }
  const std::string p = prefix + ".";
  for (auto it = checkpoint.tensors.lower_bound(p);
       it != checkpoint.tensors.end() && it->first.compare(0, p.size(), p) == 0; ++it) {
    if (!expected.count(it->first)) {
      return InvalidArgumentError(
          fmt::format("checkpoint tensor {} has no place in the model", it->first));
    }
  }
  torch::NoGradGuard no_grad;
  for (const auto& [name, t] : state) {
    at::Tensor target = t;  // shares storage with the module's tensor
    target.copy_(checkpoint.tensors.at(name));
  }
  return Status::Ok();
}

int64_t AdamSteps(const torch::optim::Adam& optimizer, const at::Tensor& param) {
  const auto& state = optimizer.state();
  auto it = state.find(StateKey(state, param));
  if (it == state.end()) return 0;
  return static_cast<const torch::optim::AdamParamState&>(*it->second).step();
}

void SaveAdamState(const torch::optim::Adam& optimizer, const std::string& prefix,
                   Checkpoint* checkpoint) {
  const auto& groups = optimizer.param_groups();
  const auto& state = optimizer.state();
  for (size_t g = 0; g < groups.size(); ++g) {
    const auto& params = groups[g].params();
    for (size_t i = 0; i < params.size(); ++i) {
      auto it = state.find(StateKey(state, params[i]));
      if (it == state.end()) continue;
      const auto& s = static_cast<const torch::optim::AdamParamState&>(*it->second);
      const std::string base = fmt::format("{}.{}.{}", prefix, g, i);
      checkpoint->tensors[base + ".step"] = at::scalar_tensor(s.step(), at::kLong);
      checkpoint->tensors[base + ".exp_avg"] = s.exp_avg().detach().to(at::kCPU).clone();
      checkpoint->tensors[base + ".exp_avg_sq"] = s.exp_avg_sq().detach().to(at::kCPU).clone();
      if (s.max_exp_avg_sq().defined()) {
        checkpoint->tensors[base + ".max_exp_avg_sq"] =
            s.max_exp_avg_sq().detach().to(at::kCPU).clone();
      }
    }
  }
}

Status LoadAdamState(const std::string& prefix, const Checkpoint& checkpoint,
                     torch::optim::Adam* optimizer) {
  auto& groups = optimizer->param_groups();
  // Validate first.
  for (size_t g = 0; g < groups.size(); ++g) {
    const auto& params = groups[g].params();
    for (size_t i = 0; i < params.size(); ++i) {
      const std::string base = fmt::format("{}.{}.{}", prefix, g, i);
      auto m = checkpoint.tensors.find(base + ".exp_avg");
      if (m == checkpoint.tensors.end()) continue;  // parameter never stepped
      if (!checkpoint.tensors.count(base + ".step") ||
          !checkpoint.tensors.count(base + ".exp_avg_sq")) {
        return InvalidArgumentError(fmt::format("checkpoint optimiser state {} is incomplete", base));
      }
      if (!m->second.sizes().equals(params[i].sizes())) {
        return InvalidArgumentError(fmt::format(
            "checkpoint optimiser state {} has shape {}, parameter has {}", base,
            ShapeString(m->second.sizes()), ShapeString(params[i].sizes())));
      }
    }
  }
  auto& state = optimizer->state();
  for (size_t g = 0; g < groups.size(); ++g) {
    const auto& params = groups[g].params();
    for (size_t i = 0; i < params.size(); ++i) {
      const std::string base = fmt::format("{}.{}.{}", prefix, g, i);
      auto m = checkpoint.tensors.find(base + ".exp_avg");
      if (m == checkpoint.tensors.end()) continue;
      auto s = std::make_unique<torch::optim::AdamParamState>();
      const auto opts = params[i].options();
      s->step(checkpoint.tensors.at(base + ".step").item<int64_t>());
      s->exp_avg(m->second.to(opts).clone());
      s->exp_avg_sq(checkpoint.tensors.at(base + ".exp_avg_sq").to(opts).clone());
      auto mx = checkpoint.tensors.find(base + ".max_exp_avg_sq");
      if (mx != checkpoint.tensors.end()) s->max_exp_avg_sq(mx->second.to(opts).clone());
      state[StateKey(state, params[i])] = std::move(s);
    }
  }
  return Status::Ok();
}

}  // namespace noctua
