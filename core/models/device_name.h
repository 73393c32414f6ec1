// ParseDevice: the device a user names on a command line or in a request ("cpu", "cuda",
// "cuda:N"), checked against what this build and machine have, so that a bad name or a
// missing GPU is an error at the boundary instead of a c10::Error deep inside a model.
// Thread-safety: safe to call from any thread.
#ifndef NOCTUA_CORE_MODELS_DEVICE_NAME_H_
#define NOCTUA_CORE_MODELS_DEVICE_NAME_H_

#include <string>

#include <c10/core/Device.h>

#include "core/util/status.h"

namespace noctua {

// INVALID_ARGUMENT for a name torch does not parse or a device type other than CPU and CUDA;
// FAILED_PRECONDITION for CUDA where this build or machine has no CUDA device, or for an
// index beyond the devices it has. `what` names the field in the message ("--device").
StatusOr<c10::Device> ParseDevice(const std::string& name, const std::string& what = "--device");

}  // namespace noctua

#endif  // NOCTUA_CORE_MODELS_DEVICE_NAME_H_
