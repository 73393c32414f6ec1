#include "server/coordinator/journal.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <ctime>

#include <fmt/format.h>
#include <spdlog/spdlog.h>
#include <zlib.h>

#include "core/util/files.h"

namespace noctua {
namespace {

constexpr char kSnapshotMagic[8] = {'N', 'O', 'C', 'T', 'S', 'N', 'A', 'P'};
constexpr uint32_t kMaxRecordBytes = Journal::kMaxRecordBytes;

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

// The frame at `pos`, if a whole and intact one starts there.
bool WholeFrameAt(const std::string& data, size_t pos, v1::JournalRecord* rec, size_t* next) {
  if (data.size() - pos < 8) return false;
  const uint32_t len = GetU32(data.data() + pos);
  if (len > kMaxRecordBytes || data.size() - pos - 8 < len) return false;
  const std::string body = data.substr(pos + 8, len);
  if (Crc32(body) != GetU32(data.data() + pos + 4) || !rec->ParseFromString(body)) return false;
  *next = pos + 8 + len;
  return true;
}

// Whether any whole frame starts after `from`: then a bad frame at `from` is damage, not an
// append that a crash cut short.
bool WholeFrameAfter(const std::string& data, size_t from) {
  v1::JournalRecord rec;
  size_t next = 0;
  for (size_t q = from + 1; q + 8 <= data.size(); ++q) {
    if (WholeFrameAt(data, q, &rec, &next)) return true;
  }
  return false;
}

struct ParsedLog {
  std::vector<v1::JournalRecord> records;
  size_t good_bytes = 0;  // the end of the last whole record
  std::string damage;     // empty, or why the bytes after good_bytes are not a torn append
};

// Parses the log's frames up to the first one that is not whole. `snapshot_seq`: the last
// record the snapshot holds (the log's records continue from it).
ParsedLog ParseLog(const std::string& data, uint64_t snapshot_seq) {
  ParsedLog out;
  size_t pos = 0;
  while (pos < data.size()) {
    v1::JournalRecord rec;
    size_t next = 0;
    if (!WholeFrameAt(data, pos, &rec, &next)) {
      const uint32_t len = data.size() - pos >= 4 ? GetU32(data.data() + pos) : 0;
      if (len > kMaxRecordBytes) {
        out.damage = fmt::format("the record at byte {} claims {} bytes", pos, len);
      } else if (WholeFrameAfter(data, pos)) {
        out.damage = fmt::format("the record at byte {} is damaged and is not the last one", pos);
      }
      break;  // else torn: the final append did not complete
    }
    // Sequence numbers run on by one, from the snapshot's last one where they pass it (the
    // log may still begin with records the snapshot holds: a crash during compaction).
    const uint64_t prev = out.records.empty() ? 0 : out.records.back().seq();
    const bool continues = out.records.empty() ? rec.seq() <= snapshot_seq + 1
                           : prev < snapshot_seq ? rec.seq() <= snapshot_seq + 1 && rec.seq() > prev
                                                 : rec.seq() == prev + 1;
    if (!continues) {
      out.damage = fmt::format("the record at byte {} has sequence number {} after {}: records "
                               "are missing", pos, rec.seq(), std::max(prev, snapshot_seq));
      break;
    }
    out.records.push_back(std::move(rec));
    pos = next;
  }
  out.good_bytes = pos;
  return out;
}

Status FsyncPath(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY);
  if (fd < 0) return ErrnoError("open " + path);
  const int rc = ::fsync(fd);
  ::close(fd);
  return rc == 0 ? Status::Ok() : ErrnoError("fsync " + path);
}

}  // namespace

Journal::Journal(std::string dir, int fd, uint64_t last_seq, int64_t records, uint64_t log_bytes)
    : dir_(std::move(dir)),
      fd_(fd),
      last_seq_(last_seq),
      records_in_log_(records),
      log_bytes_(log_bytes) {}

Journal::~Journal() {
  if (fd_ >= 0) ::close(fd_);
}

StatusOr<std::unique_ptr<Journal>> Journal::Open(const std::string& dir,
                                                 std::vector<v1::JournalRecord>* replay,
                                                 const JournalOpenOptions& options) {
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
  ParsedLog parsed = ParseLog(data, last_seq);
  const size_t good = parsed.good_bytes;
  if (!parsed.damage.empty()) {
    if (!options.salvage) {
      return DataLossError(fmt::format(
          "{}: {}; {} whole records before it. Starting with --salvage-journal keeps those, "
          "loses what came after, and moves the file aside",
          log_path, parsed.damage, parsed.records.size()));
    }
    const std::string aside = fmt::format("{}.damaged-{}", log_path, ::time(nullptr));
    if (::rename(log_path.c_str(), aside.c_str()) != 0) return ErrnoError("rename " + log_path);
    NOCTUA_RETURN_IF_ERROR(WriteFileAtomic(log_path, data.substr(0, good)));
    spdlog::error("{}: {}. Salvaged: kept the {} whole records before it, lost {} bytes after "
                  "it; the damaged file is {}", log_path, parsed.damage, parsed.records.size(),
                  data.size() - good, aside);
    data.resize(good);
  }
  std::vector<v1::JournalRecord>& logged = parsed.records;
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
  return std::unique_ptr<Journal>(new Journal(dir, fd, last_seq, count, good));
}

Status Journal::Append(v1::JournalRecord* record) {
  if (broken_) {
    return FailedPreconditionError(
        "journal: a failed append could not be cut back; restart the coordinator");
  }
  record->set_seq(last_seq_ + 1);
  std::string body;
  if (!record->SerializeToString(&body)) return InternalError("journal: cannot serialise record");
  if (body.size() > kMaxRecordBytes) {  // replay would refuse it: never write it
    return ResourceExhaustedError(fmt::format(
        "journal: a record of {} bytes is over the limit of {}", body.size(), kMaxRecordBytes));
  }
  std::string frame;
  frame.reserve(body.size() + 8);
  PutU32(&frame, static_cast<uint32_t>(body.size()));
  PutU32(&frame, Crc32(body));
  frame += body;
  const std::string path = dir_ + "/journal.log";
  Status written = WriteAll(fd_, frame, path);
  if (written.ok() && ::fdatasync(fd_) != 0) written = ErrnoError("fdatasync " + path);
  if (!written.ok()) {
    // A partial frame left in place would sit in the middle of the log once the next append
    // succeeds (damage at the next start), and this seq would be written twice.
    if (::ftruncate(fd_, static_cast<off_t>(log_bytes_)) != 0) broken_ = true;
    return written;
  }
  log_bytes_ += frame.size();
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
  log_bytes_ = 0;
  return Status::Ok();
}

}  // namespace noctua
