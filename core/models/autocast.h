// Mixed precision for the networks (docs/performance.md): a scope that turns CUDA autocast to
// bfloat16 on or off, for the convolutions of TransNet, FeatNet and the loss network, while
// everything whose precision matters (FeatNet's heads: keypoints, scores, descriptors; the
// matcher; stereo geometry; the weighted SVD; the losses' reductions) runs in float32,
// under AutocastScope(device, false) or on float32 casts of the network outputs.
// Hides the libtorch API difference (1.13: at::autocast::set_enabled; 2.x: per device type).
// Thread-safety: autocast state is thread-local; a scope affects only its own thread and must
// end on the thread that opened it. Scopes nest.
#ifndef NOCTUA_CORE_MODELS_AUTOCAST_H_
#define NOCTUA_CORE_MODELS_AUTOCAST_H_

#include <c10/core/Device.h>
#include <c10/core/ScalarType.h>

namespace noctua {

class AutocastScope {
 public:
  // enable: bf16 autocast for CUDA ops inside the scope (no effect on CPU tensors);
  // !enable: autocast off inside the scope (float32 islands). Restores the previous state.
  explicit AutocastScope(bool enable);
  ~AutocastScope();
  AutocastScope(const AutocastScope&) = delete;
  AutocastScope& operator=(const AutocastScope&) = delete;

 private:
  bool previous_enabled_;
  c10::ScalarType previous_dtype_;
};

// True while CUDA autocast is on in this thread.
bool AutocastEnabled();

}  // namespace noctua

#endif  // NOCTUA_CORE_MODELS_AUTOCAST_H_
