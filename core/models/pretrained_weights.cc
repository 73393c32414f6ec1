#include "core/models/pretrained_weights.h"

#include <cstdlib>

#include <ATen/ATen.h>
#include <fmt/format.h>

#include "core/models/tensor_checks.h"

namespace noctua {

std::string PretrainedWeightsPath(std::string_view file) {
  const char* dir = std::getenv("NOCTUA_WEIGHTS_DIR");
  if (dir != nullptr && *dir != '\0') return fmt::format("{}/{}", dir, file);
  const char* home = std::getenv("HOME");
  return fmt::format("{}/.cache/noctua/weights/{}", home != nullptr ? home : "", file);
}

StatusOr<NamedTensors> TakeExpectedTensors(const NamedTensors& tensors,
                                           const std::vector<ExpectedTensor>& expected,
                                           std::string_view what) {
  NamedTensors out;
  for (const ExpectedTensor& e : expected) {
    const at::Tensor* t = FindTensor(tensors, e.name);
    if (t == nullptr) {
      return InvalidArgumentError(fmt::format("{} weights: tensor '{}' is missing", what, e.name));
    }
    if (!t->sizes().equals(e.sizes) || t->scalar_type() != at::kFloat) {
      return InvalidArgumentError(
          fmt::format("{} weights: tensor '{}' has shape {} ({}), expected [{}] float32", what,
                      e.name, ShapeString(*t), c10::toString(t->scalar_type()),
                      fmt::join(e.sizes, ", ")));
    }
    if (!at::isfinite(*t).all().item<bool>()) {
      return InvalidArgumentError(fmt::format("{} weights: tensor '{}' is not finite", what, e.name));
    }
    out.emplace_back(e.name, *t);
  }
  return out;
}

}  // namespace noctua
