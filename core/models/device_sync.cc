#include "core/models/device_sync.h"

#include <torch/cuda.h>

namespace noctua {

void SynchronizeDevice(const c10::Device& device) {
  if (device.is_cuda()) torch::cuda::synchronize(device.has_index() ? device.index() : -1);
}

}  // namespace noctua
