// What every pretrained network's loader shares: where its converted weight file lives by
// default, and taking the tensors it reads out of a file, each checked.
// Thread-safety: pure functions.
#ifndef NOCTUA_CORE_MODELS_PRETRAINED_WEIGHTS_H_
#define NOCTUA_CORE_MODELS_PRETRAINED_WEIGHTS_H_

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "core/models/tensor_file.h"
#include "core/util/status.h"

namespace noctua {

// ${NOCTUA_WEIGHTS_DIR:-$HOME/.cache/noctua/weights}/<file>.
std::string PretrainedWeightsPath(std::string_view file);

struct ExpectedTensor {
  std::string name;
  std::vector<int64_t> sizes;
};

// The `expected` tensors of `tensors`, in that order. INVALID_ARGUMENT "<what> weights: tensor
// '<name>' ..." when one is missing, misshapen, not float32 or not finite.
StatusOr<NamedTensors> TakeExpectedTensors(const NamedTensors& tensors,
                                           const std::vector<ExpectedTensor>& expected,
                                           std::string_view what);

}  // namespace noctua

#endif  // NOCTUA_CORE_MODELS_PRETRAINED_WEIGHTS_H_
