// Checkpoints: a versioned, self-checking file of named tensors plus metadata, written
// atomically (temporary file, fsync, rename).
//
// Layout (little-endian):
//   "NOCTUACK" | u32 format version | u64 header bytes | header (JSON) | u32 crc32(header)
//   | tensor data (each tensor's bytes, contiguous, in header order) | "NOCTEND!"
// The header holds the metadata and, per tensor, name, dtype, shape, byte offset, size and
// crc32. Reading checks the magic, version, sizes (a truncated file is DATA_LOSS saying how
// many bytes are missing), every checksum, and the end marker. Tensors are stored as raw
// bytes, not torch pickles, so files move between libtorch versions (1.13 CPU, 2.11 CUDA).
// Thread-safety: functions are reentrant; a Checkpoint value is not synchronised.
#ifndef NOCTUA_CORE_INFERENCE_CHECKPOINT_H_
#define NOCTUA_CORE_INFERENCE_CHECKPOINT_H_

#include <cstdint>
#include <map>
#include <string>

#include <ATen/core/Tensor.h>

#include "core/util/status.h"

namespace noctua {

inline constexpr uint32_t kCheckpointFormatVersion = 1;

struct CheckpointMeta {
  std::string method;         // registry name: "joint", "featnet", ...
  int64_t stage = 0;          // training stage (two-stage methods: 0, then 1)
  int64_t epoch = 0;          // completed epochs of that stage
  int64_t step = 0;           // optimiser steps taken
  std::string config_json;    // the NoctuaConfig the run used
  std::string manifest_hash;  // hash of the data manifest trained on
  std::string rng_state;      // opaque, owner-defined (e.g. the sampler's state)
  std::string note;           // free text (who wrote it, why)
};

struct Checkpoint {
  CheckpointMeta meta;
  // Names are dotted paths ("featnet.encoder.0.weight", "optim.adam.3.exp_avg"). Tensors are
  // stored from the CPU, contiguous; they are read back on the CPU.
  std::map<std::string, at::Tensor> tensors;
};

// Writes atomically. INVALID_ARGUMENT for undefined tensors or unsupported dtypes.
Status WriteCheckpoint(const std::string& path, const Checkpoint& checkpoint);

// NOT_FOUND for a missing file; INVALID_ARGUMENT for a file that is not a Noctua checkpoint
// or of an unknown version; DATA_LOSS for truncation or a checksum mismatch. The message
// names the path.
StatusOr<Checkpoint> ReadCheckpoint(const std::string& path);

// The same over bytes in memory (`origin` names them in errors).
std::string SerializeCheckpoint(const Checkpoint& checkpoint, Status* status);
StatusOr<Checkpoint> ParseCheckpoint(const std::string& bytes, const std::string& origin);

}  // namespace noctua

#endif  // NOCTUA_CORE_INFERENCE_CHECKPOINT_H_
