// SHA-256 (FIPS 180-4), for content hashes: manifest checksums and disparity cache keys.
// Thread-safety: a Sha256 object is not shared; the free function is reentrant.
#ifndef NOCTUA_CORE_DATA_SHA256_H_
#define NOCTUA_CORE_DATA_SHA256_H_

#include <array>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

namespace noctua {

class Sha256 {
 public:
  Sha256();
  void Update(const void* data, size_t size);
  void Update(std::string_view s) { Update(s.data(), s.size()); }
  // The digest; the object must not be updated afterwards.
  std::array<uint8_t, 32> Finish();
  // Lower-case hex of Finish().
  std::string FinishHex();

 private:
  void Block(const uint8_t* p);
  uint32_t h_[8];
  uint8_t buffer_[64];
  size_t buffered_ = 0;
  uint64_t length_ = 0;  // bytes
};

// Lower-case hex SHA-256 of `data`.
std::string Sha256Hex(std::string_view data);

}  // namespace noctua

#endif  // NOCTUA_CORE_DATA_SHA256_H_
