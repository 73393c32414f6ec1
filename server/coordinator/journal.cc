#include "server/coordinator/journal.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include <fmt/format.h>
#include <spdlog/spdlog.h>
#include <zlib.h>

#include "core/util/files.h"

namespace noctua {
namespace {

constexpr char kSnapshotMagic[8] = {'N', 'O', 'C', 'T', 'S', 'N', 'A', 'P'};
// A record larger than this is not one we wrote: treat the frame as damaged.
constexpr uint32_t kMaxRecordBytes = 64u << 20;

uint32_t Crc32(const std::string& bytes) {
  return static_cast<uint32_t>(
      crc32(0L, reinterpret_cast<const Bytef*>(bytes.data()), static_cast<uInt>(bytes.size())));
}

void PutU32(std::string* out, uint32_t v) {
  for (int i = 0; i < 4; ++i) out->push_back(static_cast<char>((v >> (8 * i)) & 0xff));
}
uint32_t GetU32(const char* p) {
  uint32_t v = 0;
  for (int i = 0; i < 4; ++i) v |= static_cast<uint32_t>(static_cast<unsigned char>(p[i])) << (8 * i);
  return v;
}

Status ErrnoError(const std::string& what) {
  return InternalError(fmt::format("{}: {}", what, std::strerror(errno)));
}

Status WriteAll(int fd, const std::string& data, const std::string& path) {
  size_t done = 0;
  while (done < data.size()) {
    const ssize_t n = ::write(fd, data.data() + done, data.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      return ErrnoError("write " + path);
    }
    done += static_cast<size_t>(n);
  }
  return Status::Ok();
}

// Parses the log's frames; sets *good_bytes to the end of the last whole record.
Status ParseLog(const std::string& data, const std::string& path,
                std::vector<v1::JournalRecord>* out, size_t* good_bytes) {
  size_t pos = 0;
  while (pos < data.size()) {
    const size_t left = data.size() - pos;
    if (left < 8) break;  // torn header
    const uint32_t len = GetU32(data.data() + pos);
    const uint32_t crc = GetU32(data.data() + pos + 4);
    if (len > kMaxRecordBytes) {
      return DataLossError(fmt::format("{}: record at byte {} claims {} bytes", path, pos, len));
    }
    if (left - 8 < len) break;  // torn body
    const std::string body = data.substr(pos + 8, len);
    const bool last = pos + 8 + len == data.size();
    v1::JournalRecord rec;
    if (Crc32(body) != crc || !rec.ParseFromString(body)) {
      if (last) break;  // torn: the final write did not complete
      return DataLossError(
          fmt::format("{}: record at byte {} is damaged and is not the last one", path, pos));
    }
    out->push_back(std::move(rec));
    pos += 8 + len;
  }
  *good_bytes = pos;
  return Status::Ok();
}

Status FsyncPath(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY);
  if (fd < 0) return ErrnoError("open " + path);
  const int rc = ::fsync(fd);
  ::close(fd);
  return rc == 0 ? Status::Ok() : ErrnoError("fsync " + path);
}

}  // namespace

Journal::Journal(std::string dir, int fd, uint64_t last_seq, int64_t records)
    : dir_(std::move(dir)), fd_(fd), last_seq_(last_seq), records_in_log_(records) {}

Journal::~Journal() {
  if (fd_ >= 0) ::close(fd_);
}

StatusOr<std::unique_ptr<Journal>> Journal::Open(const std::string& dir,
                                                 std::vector<v1::JournalRecord>* replay) {
  NOCTUA_RETURN_IF_ERROR(MakeDirectories(dir));
  replay->clear();
  uint64_t last_seq = 0;

  const std::string snap_path = dir + "/snapshot.pb";
  if (PathExists(snap_path)) {
    NOCTUA_ASSIGN_OR_RETURN(std::string bytes, ReadFileToString(snap_path));
    v1::JournalSnapshot snap;
    if (bytes.size() < 12 || std::memcmp(bytes.data(), kSnapshotMagic, 8) != 0) {
      return DataLossError(snap_path + ": not a coordinator snapshot");
    }
    const std::string body = bytes.substr(12);
    if (Crc32(body) != GetU32(bytes.data() + 8) || !snap.ParseFromString(body)) {
      return DataLossError(snap_path + ": checksum mismatch");
    }
    last_seq = snap.last_seq();
    for (auto& r : *snap.mutable_records()) replay->push_back(std::move(r));
  }

  const std::string log_path = dir + "/journal.log";
  std::string data;
  if (PathExists(log_path)) {
    NOCTUA_ASSIGN_OR_RETURN(data, ReadFileToString(log_path));
  }
  std::vector<v1::JournalRecord> logged;
  size_t good = 0;
  NOCTUA_RETURN_IF_ERROR(ParseLog(data, log_path, &logged, &good));
  const int fd = ::open(log_path.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (fd < 0) return ErrnoError("open " + log_path);
  if (good < data.size()) {
    spdlog::warn("{}: dropping a torn final record ({} bytes)", log_path, data.size() - good);
    if (::ftruncate(fd, static_cast<off_t>(good)) != 0 || ::fsync(fd) != 0) {
      Status s = ErrnoError("truncate " + log_path);
      ::close(fd);
      return s;
    }
  }
  int64_t count = 0;
  for (auto& r : logged) {
    if (r.seq() <= last_seq) continue;  // already in the snapshot
    last_seq = r.seq();
    replay->push_back(std::move(r));
    ++count;
  }
  if (Status s = FsyncPath(dir); !s.ok()) {
    ::close(fd);
    return s;
  }
  return std::unique_ptr<Journal>(new Journal(dir, fd, last_seq, count));
}

Status Journal::Append(v1::JournalRecord* record) {
  record->set_seq(last_seq_ + 1);
  std::string body;
  if (!record->SerializeToString(&body)) return InternalError("journal: cannot serialise record");
  std::string frame;
  frame.reserve(body.size() + 8);
  PutU32(&frame, static_cast<uint32_t>(body.size()));
  PutU32(&frame, Crc32(body));
  frame += body;
  const std::string path = dir_ + "/journal.log";
  NOCTUA_RETURN_IF_ERROR(WriteAll(fd_, frame, path));
  if (::fdatasync(fd_) != 0) return ErrnoError("fdatasync " + path);
  ++last_seq_;
  ++records_in_log_;
  return Status::Ok();
}

Status Journal::Compact(const std::vector<v1::JournalRecord>& live) {
  v1::JournalSnapshot snap;
  snap.set_last_seq(last_seq_);
  for (const auto& r : live) *snap.add_records() = r;
  std::string body;
  if (!snap.SerializeToString(&body)) return InternalError("journal: cannot serialise snapshot");
  std::string bytes(kSnapshotMagic, 8);
  PutU32(&bytes, Crc32(body));
  bytes += body;
  NOCTUA_RETURN_IF_ERROR(WriteFileAtomic(dir_ + "/snapshot.pb", bytes));
  const std::string path = dir_ + "/journal.log";
  if (::ftruncate(fd_, 0) != 0 || ::fsync(fd_) != 0) return ErrnoError("truncate " + path);
  records_in_log_ = 0;
  return Status::Ok();
}

}  // namespace noctua
