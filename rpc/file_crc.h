// The checksum a CheckpointRef carries: zlib's crc32 of a whole file, read in 1 MiB chunks.
// Shared by the coordinator (verifying commits) and the workers (verifying restores).
#ifndef NOCTUA_RPC_FILE_CRC_H_
#define NOCTUA_RPC_FILE_CRC_H_

#include <cstdint>
#include <string>

#include "core/util/status.h"

namespace noctua {

// NOT_FOUND when the file cannot be opened, DATA_LOSS on a read error.
StatusOr<uint32_t> FileCrc32(const std::string& path);

}  // namespace noctua

#endif  // NOCTUA_RPC_FILE_CRC_H_
