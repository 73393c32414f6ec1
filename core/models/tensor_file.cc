#include "core/models/tensor_file.h"

#include <cstring>
#include <set>

#include <ATen/ATen.h>
#include <fmt/format.h>

#include "core/models/tensor_checks.h"
#include "core/util/files.h"

namespace noctua {
namespace {

constexpr char kMagic[8] = {'N', 'O', 'C', 'T', 'N', 'T', 'F', '1'};
constexpr char kEnd[8] = {'N', 'T', 'F', 'E', 'N', 'D', '0', '1'};
constexpr int kMaxDims = 8;

static_assert(sizeof(float) == 4 && sizeof(double) == 8, "IEEE float sizes expected");

bool HostIsLittleEndian() {
  const uint16_t one = 1;
  unsigned char b;
  std::memcpy(&b, &one, 1);
  return b == 1;
}

struct DtypeInfo {
  uint8_t code;
  at::ScalarType type;
  size_t size;
};
constexpr DtypeInfo kDtypes[] = {
    {1, at::kFloat, 4}, {2, at::kDouble, 8}, {3, at::kLong, 8}};

class Reader {
 public:
  Reader(std::string_view bytes, std::string_view origin) : b_(bytes), origin_(origin) {}

  Status Take(void* out, size_t n, std::string_view what) {
    if (b_.size() - pos_ < n) {
      return DataLossError(fmt::format("{}: truncated at byte {} while reading {}", origin_, pos_,
                                       what));
    }
    std::memcpy(out, b_.data() + pos_, n);
    pos_ += n;
    return Status::Ok();
  }
  size_t pos() const { return pos_; }
  size_t remaining() const { return b_.size() - pos_; }

 private:
  std::string_view b_;
  std::string_view origin_;
  size_t pos_ = 0;
};

template <typename T>
void Append(std::string* out, T v) {
  char buf[sizeof(T)];
  std::memcpy(buf, &v, sizeof(T));
  out->append(buf, sizeof(T));
}

}  // namespace

StatusOr<NamedTensors> ParseTensorFile(std::string_view bytes, std::string_view origin) {
  if (!HostIsLittleEndian()) return UnimplementedError("tensor files need a little-endian host");
  return CatchTorchErrors(origin, [&]() -> StatusOr<NamedTensors> {
    Reader r(bytes, origin);
    char magic[8];
    NOCTUA_RETURN_IF_ERROR(r.Take(magic, 8, "the magic"));
    if (std::memcmp(magic, kMagic, 8) != 0) {
      return InvalidArgumentError(
          fmt::format("{}: not a Noctua tensor file (magic is not NOCTNTF1)", origin));
    }
    uint32_t count = 0;
    NOCTUA_RETURN_IF_ERROR(r.Take(&count, 4, "the tensor count"));
    NamedTensors out;
    std::set<std::string> names;
    for (uint32_t i = 0; i < count; ++i) {
      const std::string what = fmt::format("tensor {} of {}", i, count);
      uint32_t len = 0;
      NOCTUA_RETURN_IF_ERROR(r.Take(&len, 4, what + " name length"));
      if (len == 0 || len > r.remaining()) {
        return DataLossError(fmt::format("{}: {} has a bad name length {}", origin, what, len));
      }
      std::string name(len, '\0');
      NOCTUA_RETURN_IF_ERROR(r.Take(name.data(), len, what + " name"));
      if (!names.insert(name).second) {
        return InvalidArgumentError(fmt::format("{}: tensor '{}' appears twice", origin, name));
      }
      uint8_t code = 0, ndim = 0;
      NOCTUA_RETURN_IF_ERROR(r.Take(&code, 1, name + " dtype"));
      NOCTUA_RETURN_IF_ERROR(r.Take(&ndim, 1, name + " rank"));
      const DtypeInfo* dt = nullptr;
      for (const DtypeInfo& d : kDtypes) {
        if (d.code == code) dt = &d;
      }
      if (dt == nullptr) {
        return InvalidArgumentError(
            fmt::format("{}: tensor '{}' has unknown dtype code {}", origin, name, code));
      }
      if (ndim > kMaxDims) {
        return InvalidArgumentError(
            fmt::format("{}: tensor '{}' has {} dimensions (at most {})", origin, name, ndim,
                        kMaxDims));
      }
      std::vector<int64_t> sizes(ndim);
      uint64_t numel = 1;
      for (uint8_t d = 0; d < ndim; ++d) {
        NOCTUA_RETURN_IF_ERROR(r.Take(&sizes[d], 8, name + " sizes"));
        if (sizes[d] < 0) {
          return DataLossError(fmt::format("{}: tensor '{}' has a negative size", origin, name));
        }
        if (sizes[d] > 0 && numel > (uint64_t{1} << 40) / static_cast<uint64_t>(sizes[d])) {
          return DataLossError(fmt::format("{}: tensor '{}' is implausibly large", origin, name));
        }
        numel *= static_cast<uint64_t>(sizes[d]);
      }
      const uint64_t nbytes = numel * dt->size;
      if (nbytes > r.remaining()) {
        return DataLossError(fmt::format("{}: truncated inside the data of tensor '{}'", origin,
                                         name));
      }
      at::Tensor t = at::empty(sizes, at::TensorOptions().dtype(dt->type));
      NOCTUA_RETURN_IF_ERROR(r.Take(t.data_ptr(), nbytes, name + " data"));
      out.emplace_back(std::move(name), std::move(t));
    }
    char end[8];
    NOCTUA_RETURN_IF_ERROR(r.Take(end, 8, "the end marker"));
    if (std::memcmp(end, kEnd, 8) != 0) {
      return DataLossError(fmt::format("{}: bad end marker (corrupt file)", origin));
    }
    if (r.remaining() != 0) {
      return DataLossError(
          fmt::format("{}: {} unexpected bytes after the end marker", origin, r.remaining()));
    }
    return out;
  });
}

StatusOr<NamedTensors> ReadTensorFile(const std::string& path) {
  NOCTUA_ASSIGN_OR_RETURN(std::string bytes, ReadFileToString(path));
  return ParseTensorFile(bytes, path);
}

StatusOr<std::string> SerializeTensors(const NamedTensors& tensors) {
  if (!HostIsLittleEndian()) return UnimplementedError("tensor files need a little-endian host");
  return CatchTorchErrors("serialize tensors", [&]() -> StatusOr<std::string> {
    std::string out(kMagic, 8);
    Append<uint32_t>(&out, static_cast<uint32_t>(tensors.size()));
    std::set<std::string> names;
    for (const auto& [name, tensor] : tensors) {
      if (name.empty() || !names.insert(name).second) {
        return InvalidArgumentError(fmt::format("tensor name '{}' is empty or repeated", name));
      }
      if (!tensor.defined()) {
        return InvalidArgumentError(fmt::format("tensor '{}' is undefined", name));
      }
      const DtypeInfo* dt = nullptr;
      for (const DtypeInfo& d : kDtypes) {
        if (d.type == tensor.scalar_type()) dt = &d;
      }
      if (dt == nullptr || tensor.dim() > kMaxDims) {
        return InvalidArgumentError(fmt::format(
            "tensor '{}': only float32, float64 and int64 of rank <= 8 can be written", name));
      }
      Append<uint32_t>(&out, static_cast<uint32_t>(name.size()));
      out += name;
      Append<uint8_t>(&out, dt->code);
      Append<uint8_t>(&out, static_cast<uint8_t>(tensor.dim()));
      for (int64_t d = 0; d < tensor.dim(); ++d) Append<int64_t>(&out, tensor.size(d));
      at::Tensor c = tensor.detach().to(at::kCPU).contiguous();
      out.append(static_cast<const char*>(c.data_ptr()), c.numel() * dt->size);
    }
    out.append(kEnd, 8);
    return out;
  });
}

Status WriteTensorFile(const std::string& path, const NamedTensors& tensors) {
  NOCTUA_ASSIGN_OR_RETURN(std::string bytes, SerializeTensors(tensors));
  return WriteFileAtomic(path, bytes);
}

const at::Tensor* FindTensor(const NamedTensors& tensors, std::string_view name) {
  for (const auto& [n, t] : tensors) {
    if (n == name) return &t;
  }
  return nullptr;
}

}  // namespace noctua
