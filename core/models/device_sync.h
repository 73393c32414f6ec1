// SynchronizeDevice: waits until a device has finished its queued work, so that wall-clock
// timings charge each stage its own kernels. A no-op on the CPU.
// Thread-safety: safe to call from any thread (it waits on the whole device).
#ifndef NOCTUA_CORE_MODELS_DEVICE_SYNC_H_
#define NOCTUA_CORE_MODELS_DEVICE_SYNC_H_

#include <c10/core/Device.h>

namespace noctua {

void SynchronizeDevice(const c10::Device& device);

}  // namespace noctua

#endif  // NOCTUA_CORE_MODELS_DEVICE_SYNC_H_
