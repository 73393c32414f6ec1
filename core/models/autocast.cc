#include "core/models/autocast.h"

#include <ATen/autocast_mode.h>
#include <torch/version.h>

namespace noctua {
namespace {

#if TORCH_VERSION_MAJOR >= 2 && (TORCH_VERSION_MAJOR > 2 || TORCH_VERSION_MINOR >= 4)
bool Enabled() { return at::autocast::is_autocast_enabled(at::kCUDA); }
void SetEnabled(bool on) { at::autocast::set_autocast_enabled(at::kCUDA, on); }
c10::ScalarType Dtype() { return at::autocast::get_autocast_dtype(at::kCUDA); }
void SetDtype(c10::ScalarType t) { at::autocast::set_autocast_dtype(at::kCUDA, t); }
#else
bool Enabled() { return at::autocast::is_enabled(); }
void SetEnabled(bool on) { at::autocast::set_enabled(on); }
c10::ScalarType Dtype() { return at::autocast::get_autocast_gpu_dtype(); }
void SetDtype(c10::ScalarType t) { at::autocast::set_autocast_gpu_dtype(t); }
#endif

}  // namespace

AutocastScope::AutocastScope(bool enable)
    : previous_enabled_(Enabled()), previous_dtype_(Dtype()) {
  SetEnabled(enable);
  if (enable) SetDtype(c10::kBFloat16);
  at::autocast::increment_nesting();
}

AutocastScope::~AutocastScope() {
  // As torch.autocast's __exit__: the cast cache lives until the outermost scope ends.
  if (at::autocast::decrement_nesting() == 0) at::autocast::clear_cache();
  SetEnabled(previous_enabled_);
  SetDtype(previous_dtype_);
}

bool AutocastEnabled() { return Enabled(); }

}  // namespace noctua
