#include "core/inference/checkpoint.h"

#include <cstring>

#include <ATen/ATen.h>
#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <zlib.h>

#include "core/util/files.h"

namespace noctua {
namespace {

using nlohmann::json;

constexpr char kMagic[8] = {'N', 'O', 'C', 'T', 'U', 'A', 'C', 'K'};
constexpr char kEndMagic[8] = {'N', 'O', 'C', 'T', 'E', 'N', 'D', '!'};

uint32_t Crc32(const void* data, size_t n) {
  uLong crc = crc32(0L, Z_NULL, 0);
  const auto* p = static_cast<const Bytef*>(data);
  while (n > 0) {  // zlib takes uInt lengths
    const uInt chunk = static_cast<uInt>(std::min<size_t>(n, 1u << 30));
    crc = crc32(crc, p, chunk);
    p += chunk;
    n -= chunk;
  }
  return static_cast<uint32_t>(crc);
}

template <typename T>
void PutLE(std::string* out, T v) {
  for (size_t i = 0; i < sizeof(T); ++i) out->push_back(static_cast<char>((v >> (8 * i)) & 0xff));
}

template <typename T>
T GetLE(const std::string& in, size_t pos) {
  T v = 0;
  for (size_t i = 0; i < sizeof(T); ++i) {
    v |= static_cast<T>(static_cast<uint8_t>(in[pos + i])) << (8 * i);
  }
  return v;
}

const char* DtypeName(at::ScalarType t) {
  switch (t) {
    case at::kFloat: return "float32";
    case at::kDouble: return "float64";
    case at::kHalf: return "float16";
    case at::kBFloat16: return "bfloat16";
    case at::kLong: return "int64";
    case at::kInt: return "int32";
    case at::kByte: return "uint8";
    case at::kBool: return "bool";
    default: return nullptr;
  }
}

bool DtypeFromName(const std::string& name, at::ScalarType* t) {
  static const std::pair<const char*, at::ScalarType> kTable[] = {
      {"float32", at::kFloat}, {"float64", at::kDouble}, {"float16", at::kHalf},
      {"bfloat16", at::kBFloat16}, {"int64", at::kLong}, {"int32", at::kInt},
      {"uint8", at::kByte}, {"bool", at::kBool}};
  for (const auto& [n, v] : kTable) {
    if (name == n) {
      *t = v;
      return true;
    }
  }
  return false;
}

std::string ToHex(const std::string& bytes) {
  static const char* kDigits = "0123456789abcdef";
  std::string out;
  out.reserve(2 * bytes.size());
  for (unsigned char c : bytes) {
    out.push_back(kDigits[c >> 4]);
    out.push_back(kDigits[c & 15]);
  }
  return out;
}

bool FromHex(const std::string& hex, std::string* out) {
  if (hex.size() % 2) return false;
  auto nibble = [](char c) -> int {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    return -1;
  };
  out->clear();
  for (size_t i = 0; i < hex.size(); i += 2) {
    const int hi = nibble(hex[i]), lo = nibble(hex[i + 1]);
    if (hi < 0 || lo < 0) return false;
    out->push_back(static_cast<char>(hi * 16 + lo));
  }
  return true;
}

}  // namespace

std::string SerializeCheckpoint(const Checkpoint& ck, Status* status) {
  *status = Status::Ok();
  json header;
  header["method"] = ck.meta.method;
  header["stage"] = ck.meta.stage;
  header["epoch"] = ck.meta.epoch;
  header["step"] = ck.meta.step;
  header["config"] = ck.meta.config_json;
  header["manifest_hash"] = ck.meta.manifest_hash;
  header["rng_state"] = ToHex(ck.meta.rng_state);  // opaque bytes
  header["note"] = ck.meta.note;
  json index = json::array();
  std::string data;
  for (const auto& [name, tensor] : ck.tensors) {
    if (!tensor.defined()) {
      *status = InvalidArgumentError(fmt::format("checkpoint tensor {}: undefined", name));
      return {};
    }
    const char* dtype = DtypeName(tensor.scalar_type());
    if (!dtype) {
      *status = InvalidArgumentError(
          fmt::format("checkpoint tensor {}: unsupported dtype {}", name,
                      c10::toString(tensor.scalar_type())));
      return {};
    }
    at::Tensor cpu = tensor.detach().to(at::kCPU).contiguous();
    const size_t nbytes = static_cast<size_t>(cpu.numel()) * cpu.element_size();
    json entry;
    entry["name"] = name;
    entry["dtype"] = dtype;
    entry["shape"] = cpu.sizes().vec();
    entry["offset"] = data.size();
    entry["bytes"] = nbytes;
    entry["crc32"] = Crc32(cpu.data_ptr(), nbytes);
    index.push_back(std::move(entry));
    data.append(static_cast<const char*>(cpu.data_ptr()), nbytes);
  }
  header["tensors"] = std::move(index);
  header["data_bytes"] = data.size();
  // Text fields are the caller's; invalid UTF-8 in them is replaced rather than fatal.
  const std::string header_text = header.dump(-1, ' ', false, json::error_handler_t::replace);

  std::string out;
  out.reserve(8 + 4 + 8 + header_text.size() + 4 + data.size() + 8);
  out.append(kMagic, 8);
  PutLE<uint32_t>(&out, kCheckpointFormatVersion);
  PutLE<uint64_t>(&out, header_text.size());
  out += header_text;
  PutLE<uint32_t>(&out, Crc32(header_text.data(), header_text.size()));
  out += data;
  out.append(kEndMagic, 8);
  return out;
}

StatusOr<Checkpoint> ParseCheckpoint(const std::string& in, const std::string& origin) {
  auto loss = [&](const std::string& what) {
    return DataLossError(fmt::format("checkpoint {}: {}", origin, what));
  };
  if (in.size() < 20 || std::memcmp(in.data(), kMagic, 8) != 0) {
    return InvalidArgumentError(
        fmt::format("checkpoint {}: not a Noctua checkpoint (no NOCTUACK header)", origin));
  }
  const uint32_t version = GetLE<uint32_t>(in, 8);
  if (version != kCheckpointFormatVersion) {
    return InvalidArgumentError(fmt::format(
        "checkpoint {}: format version {} (this build reads {})", origin, version,
        kCheckpointFormatVersion));
  }
  const uint64_t header_len = GetLE<uint64_t>(in, 12);
  const size_t header_pos = 20;
  if (header_len > in.size() || header_pos + header_len + 4 > in.size()) {
    return loss(fmt::format("truncated: header of {} bytes, file has {}", header_len, in.size()));
  }
  const std::string header_text = in.substr(header_pos, header_len);
  if (GetLE<uint32_t>(in, header_pos + header_len) != Crc32(header_text.data(), header_len)) {
    return loss("header checksum mismatch");
  }
  json header = json::parse(header_text, nullptr, /*allow_exceptions=*/false);
  if (header.is_discarded() || !header.is_object()) return loss("header is not valid JSON");

  Checkpoint ck;
  try {
    const size_t data_pos = header_pos + header_len + 4;
    const uint64_t data_bytes = header.at("data_bytes").get<uint64_t>();
    const size_t expected = data_pos + data_bytes + 8;
    if (in.size() < expected) {
      return loss(fmt::format("truncated: {} bytes expected, {} present ({} missing)", expected,
                              in.size(), expected - in.size()));
    }
    if (in.size() > expected) {
      return loss(fmt::format("{} unexpected trailing bytes", in.size() - expected));
    }
    if (std::memcmp(in.data() + data_pos + data_bytes, kEndMagic, 8) != 0) {
      return loss("end marker missing");
    }
    ck.meta.method = header.at("method").get<std::string>();
    ck.meta.stage = header.at("stage").get<int64_t>();
    ck.meta.epoch = header.at("epoch").get<int64_t>();
    ck.meta.step = header.at("step").get<int64_t>();
    ck.meta.config_json = header.at("config").get<std::string>();
    ck.meta.manifest_hash = header.at("manifest_hash").get<std::string>();
    if (!FromHex(header.at("rng_state").get<std::string>(), &ck.meta.rng_state)) {
      return loss("rng_state is not hex");
    }
    ck.meta.note = header.at("note").get<std::string>();
    for (const json& e : header.at("tensors")) {
      const std::string name = e.at("name").get<std::string>();
      at::ScalarType dtype;
      if (!DtypeFromName(e.at("dtype").get<std::string>(), &dtype)) {
        return loss(fmt::format("tensor {}: unknown dtype", name));
      }
      const std::vector<int64_t> shape = e.at("shape").get<std::vector<int64_t>>();
      const uint64_t offset = e.at("offset").get<uint64_t>();
      const uint64_t bytes = e.at("bytes").get<uint64_t>();
      at::Tensor t = at::empty(shape, at::TensorOptions().dtype(dtype));
      if (static_cast<uint64_t>(t.numel()) * t.element_size() != bytes ||
          offset + bytes > data_bytes) {
        return loss(fmt::format("tensor {}: inconsistent size", name));
      }
      const char* src = in.data() + data_pos + offset;
      if (Crc32(src, bytes) != e.at("crc32").get<uint32_t>()) {
        return loss(fmt::format("tensor {}: checksum mismatch", name));
      }
      std::memcpy(t.data_ptr(), src, bytes);
      ck.tensors.emplace(name, std::move(t));
    }
  } catch (const std::exception& e) {
    return loss(fmt::format("malformed header: {}", e.what()));
  }
  return ck;
}

Status WriteCheckpoint(const std::string& path, const Checkpoint& checkpoint) {
  Status s;
  const std::string bytes = SerializeCheckpoint(checkpoint, &s);
  NOCTUA_RETURN_IF_ERROR(s.WithContext(path));
  return WriteFileAtomic(path, bytes);
}

StatusOr<Checkpoint> ReadCheckpoint(const std::string& path) {
  NOCTUA_ASSIGN_OR_RETURN(std::string bytes, ReadFileToString(path));
  return ParseCheckpoint(bytes, path);
}

}  // namespace noctua
