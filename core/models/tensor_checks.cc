#include "core/models/tensor_checks.h"

#include <fmt/format.h>

namespace noctua {

std::string ShapeString(const at::Tensor& t) {
  if (!t.defined()) return "undefined";
  std::string s = "[";
  for (int64_t i = 0; i < t.dim(); ++i) s += (i ? ", " : "") + std::to_string(t.size(i));
  return s + "]";
}

Status CheckShape(const at::Tensor& t, std::string_view name,
                  std::initializer_list<int64_t> dims) {
  std::string want = "[";
  int64_t i = 0;
  for (int64_t d : dims) want += (i++ ? ", " : "") + (d < 0 ? std::string("*") : std::to_string(d));
  want += "]";
  bool ok = t.defined() && t.dim() == static_cast<int64_t>(dims.size());
  if (ok) {
    i = 0;
    for (int64_t d : dims) {
      if (d >= 0 && t.size(i) != d) ok = false;
      ++i;
    }
  }
  if (!ok) {
    return InvalidArgumentError(
        fmt::format("{}: expected shape {}, got {}", name, want, ShapeString(t)));
  }
  return Status::Ok();
}

Status CheckFloating(const at::Tensor& t, std::string_view name) {
  if (!t.defined() || !at::isFloatingType(t.scalar_type())) {
    return InvalidArgumentError(fmt::format("{}: expected a floating-point tensor", name));
  }
  return Status::Ok();
}

Status CheckImageBatch(const at::Tensor& t, std::string_view name, int64_t channels,
                       int64_t multiple) {
  NOCTUA_RETURN_IF_ERROR(CheckShape(t, name, {-1, channels, -1, -1}));
  NOCTUA_RETURN_IF_ERROR(CheckFloating(t, name));
  const int64_t h = t.size(2), w = t.size(3);
  if (t.size(0) < 1 || h < multiple || w < multiple || h % multiple != 0 || w % multiple != 0) {
    return InvalidArgumentError(fmt::format(
        "{}: image size {} x {} (W x H) must be a positive multiple of {} in both", name, w, h,
        multiple));
  }
  return Status::Ok();
}

}  // namespace noctua
