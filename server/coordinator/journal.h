// The coordinator's persistent state: an append-only journal of JournalRecords
// (proto/noctua/v1/jobs.proto), fsynced after every record, plus an occasional snapshot
// that compacts it.
//
// Files in the state directory:
//   journal.log   records framed as  u32 length | u32 crc32(bytes) | bytes  (little-endian)
//   snapshot.pb   "NOCTSNAP" | u32 crc32 | JournalSnapshot, written atomically
// A record torn by a crash mid-append (a short frame, or a bad checksum in the last frame)
// is dropped and the file truncated back to the last whole record. Anything else is damage,
// not a torn append: a bad frame followed by more data, a length field that overruns the file
// while a whole record follows it, a break in the sequence numbers. Damage is DATA_LOSS and
// the coordinator refuses to start rather than guess, unless told to salvage: then the whole
// records before the damage are kept and the damaged file is set aside beside them
// (journal.log.damaged-<unix time>) for a person to look at. An append that fails leaves
// nothing behind (the file is cut back to its last whole record), and the writer refuses
// records over the size that replay accepts. Compaction writes the snapshot first and then empties the log;
// records already in the snapshot (seq <= last_seq) are skipped on replay, so a crash
// between the two steps loses nothing and applies nothing twice.
// Thread-safety: not synchronised; the JobStore calls it under its own lock.
#ifndef NOCTUA_SERVER_COORDINATOR_JOURNAL_H_
#define NOCTUA_SERVER_COORDINATOR_JOURNAL_H_

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/util/status.h"
#include "noctua/v1/jobs.pb.h"

namespace noctua {

struct JournalOpenOptions {
  // On damage in the log: keep the whole records before it (and move the damaged file
  // aside) instead of failing with DATA_LOSS. Records after the damage are lost.
  bool salvage = false;
};

class Journal {
 public:
  // The largest record body the journal writes or reads back.
  static constexpr uint32_t kMaxRecordBytes = 64u << 20;

  // Opens (creating if needed) the journal in `dir` and returns, in *replay, every record
  // to apply, in order: the snapshot's, then the log's newer ones.
  static StatusOr<std::unique_ptr<Journal>> Open(const std::string& dir,
                                                 std::vector<v1::JournalRecord>* replay,
                                                 const JournalOpenOptions& options = {});
  ~Journal();
  Journal(const Journal&) = delete;
  Journal& operator=(const Journal&) = delete;

  // Assigns record->seq, appends it and fsyncs. RESOURCE_EXHAUSTED for a record over
  // kMaxRecordBytes. On any error nothing is written: the file is cut back to where it was
  // (if even that fails, every later Append is FAILED_PRECONDITION: restart the process).
  Status Append(v1::JournalRecord* record);

  // Replaces everything with `live` (records that rebuild the current state; their seq are
  // kept) and empties the log.
  Status Compact(const std::vector<v1::JournalRecord>& live);

  uint64_t last_seq() const { return last_seq_; }
  int64_t records_in_log() const { return records_in_log_; }

 private:
  Journal(std::string dir, int fd, uint64_t last_seq, int64_t records, uint64_t log_bytes);

  std::string dir_;
  int fd_ = -1;
  uint64_t last_seq_ = 0;
  int64_t records_in_log_ = 0;
  uint64_t log_bytes_ = 0;  // the log's size up to its last whole record
  bool broken_ = false;     // a failed append could not be cut back
};

}  // namespace noctua

#endif  // NOCTUA_SERVER_COORDINATOR_JOURNAL_H_
