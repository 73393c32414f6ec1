// A small named-tensor file format (".ntf"): what tools/convert_vgg16.py writes and the VGG16
// loader reads. No pickle, no TorchScript: any language can write it with a few lines.
//
// Layout (little-endian throughout):
//   8 bytes   magic "NOCTNTF1"
//   u32       number of tensors T
//   T times:
//     u32     name length L, then L bytes of name (UTF-8, no terminator)
//     u8      dtype: 1 = float32, 2 = float64, 3 = int64
//     u8      number of dimensions D (0 .. 8)
//     D x i64 sizes (each >= 0)
//     data    prod(sizes) elements in C (row-major) order
//   8 bytes   end marker "NTFEND01"
// Names are unique. A truncated file, a wrong magic, an unknown dtype or trailing bytes are
// DATA_LOSS / INVALID_ARGUMENT errors naming the file and the offending tensor.
// Thread-safety: pure functions.
#ifndef NOCTUA_CORE_MODELS_TENSOR_FILE_H_
#define NOCTUA_CORE_MODELS_TENSOR_FILE_H_

#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include <ATen/core/Tensor.h>

#include "core/util/status.h"

namespace noctua {

// In file order. Tensors are CPU, contiguous, and own their memory.
using NamedTensors = std::vector<std::pair<std::string, at::Tensor>>;

StatusOr<NamedTensors> ParseTensorFile(std::string_view bytes, std::string_view origin);
StatusOr<NamedTensors> ReadTensorFile(const std::string& path);

// Float32, float64 and int64 tensors on any device (copied to the CPU). INVALID_ARGUMENT for
// other dtypes, duplicate or empty names.
StatusOr<std::string> SerializeTensors(const NamedTensors& tensors);
// Atomically (temporary file, fsync, rename).
Status WriteTensorFile(const std::string& path, const NamedTensors& tensors);

// The tensor called `name`, or nullptr.
const at::Tensor* FindTensor(const NamedTensors& tensors, std::string_view name);

}  // namespace noctua

#endif  // NOCTUA_CORE_MODELS_TENSOR_FILE_H_
