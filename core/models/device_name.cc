#include "core/models/device_name.h"

#include <exception>

#include <fmt/format.h>
#include <torch/cuda.h>

namespace noctua {

StatusOr<c10::Device> ParseDevice(const std::string& name, const std::string& what) {
  c10::Device device(c10::kCPU);
  try {
    device = c10::Device(name);
  } catch (const std::exception&) {
    return InvalidArgumentError(
        fmt::format("{} {}: not a device (cpu, cuda, cuda:N)", what, name));
  }
  if (device.is_cpu()) return device;
  if (!device.is_cuda()) {
    return InvalidArgumentError(fmt::format("{} {}: only cpu and cuda devices are supported",
                                            what, name));
  }
  const int64_t count = torch::cuda::is_available() ? torch::cuda::device_count() : 0;
  if (count == 0) {
    return FailedPreconditionError(fmt::format(
        "{} {}: no CUDA device here (a CPU-only libtorch, or no GPU visible)", what, name));
  }
  if (device.has_index() && device.index() >= count) {
    return FailedPreconditionError(
        fmt::format("{} {}: this machine has {} CUDA device(s)", what, name, count));
  }
  return device;
}

}  // namespace noctua
