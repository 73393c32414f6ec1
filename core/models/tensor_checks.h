// Argument checks for tensors at module boundaries, and the one place torch exceptions turn
// into Status values.
// Thread-safety: pure functions.
#ifndef NOCTUA_CORE_MODELS_TENSOR_CHECKS_H_
#define NOCTUA_CORE_MODELS_TENSOR_CHECKS_H_

#include <exception>
#include <initializer_list>
#include <string>
#include <string_view>

#include <ATen/core/Tensor.h>

#include "core/util/status.h"

namespace noctua {

// "[2, 3, 64, 48]", or "undefined".
std::string ShapeString(const at::Tensor& t);

// INVALID_ARGUMENT naming `name` unless `t` is defined and has exactly dims.size() dimensions,
// each equal to the given size (-1 accepts any size).
Status CheckShape(const at::Tensor& t, std::string_view name,
                  std::initializer_list<int64_t> dims);

// INVALID_ARGUMENT unless `t` is a floating-point tensor.
Status CheckFloating(const at::Tensor& t, std::string_view name);

// INVALID_ARGUMENT unless an N x C x H x W image batch with C == channels (-1: any) and H, W
// positive multiples of `multiple`.
Status CheckImageBatch(const at::Tensor& t, std::string_view name, int64_t channels,
                       int64_t multiple);

// Runs f (returning Status or StatusOr<T>) and turns any exception escaping it (c10::Error
// from torch, std::bad_alloc, ...) into INTERNAL (RESOURCE_EXHAUSTED for out-of-memory)
// prefixed by `what`.
template <typename F>
auto CatchTorchErrors(std::string_view what, F&& f) -> decltype(f()) {
  try {
    return f();
  } catch (const std::bad_alloc&) {
    return ResourceExhaustedError(std::string(what) + ": out of memory");
  } catch (const std::exception& e) {
    std::string msg = e.what();
    // torch appends a C++ backtrace to its messages: keep the first line.
    const size_t nl = msg.find('\n');
    if (nl != std::string::npos) msg.resize(nl);
    if (msg.find("out of memory") != std::string::npos) {
      return ResourceExhaustedError(std::string(what) + ": " + msg);
    }
    return InternalError(std::string(what) + ": " + msg);
  }
}

}  // namespace noctua

#endif  // NOCTUA_CORE_MODELS_TENSOR_CHECKS_H_
