#include "rpc/file_crc.h"

#include <cstdio>
#include <vector>

#include <zlib.h>

namespace noctua {

StatusOr<uint32_t> FileCrc32(const std::string& path) {
  FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) return NotFoundError(path + ": cannot open");
  uLong crc = crc32(0L, Z_NULL, 0);
  std::vector<unsigned char> buf(1 << 20);
  size_t n;
  while ((n = std::fread(buf.data(), 1, buf.size(), f)) > 0) {
    crc = crc32(crc, buf.data(), static_cast<uInt>(n));
  }
  const bool err = std::ferror(f) != 0;
  std::fclose(f);
  if (err) return DataLossError(path + ": read error");
  return static_cast<uint32_t>(crc);
}

}  // namespace noctua
