// The coordinator's persistent state: an append-only journal of JournalRecords
// (proto/noctua/v1/jobs.proto), fsynced after every record, plus an occasional snapshot
// that compacts it.
//
// Files in the state directory:
//   journal.log   records framed as  u32 length | u32 crc32(bytes) | bytes  (little-endian)
//   snapshot.pb   "NOCTSNAP" | u32 crc32 | JournalSnapshot, written atomically
// A record torn by a crash mid-append (a short frame, or a bad checksum in the last frame)
// is dropped and the file truncated back to the last whole record; a bad frame followed by
// more data is DATA_LOSS (the file was damaged, not torn) and the coordinator refuses to
// start rather than guess. Compaction writes the snapshot first and then empties the log;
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

class Journal {
 public:
  // Opens (creating if needed) the journal in `dir` and returns, in *replay, every record
  // to apply, in order: the snapshot's, then the log's newer ones.
  static StatusOr<std::unique_ptr<Journal>> Open(const std::string& dir,
                                                 std::vector<v1::JournalRecord>* replay);
  ~Journal();
  Journal(const Journal&) = delete;
  Journal& operator=(const Journal&) = delete;

  // Assigns record->seq, appends it and fsyncs. On error nothing is assumed written.
  Status Append(v1::JournalRecord* record);

  // Replaces everything with `live` (records that rebuild the current state; their seq are
  // kept) and empties the log.
  Status Compact(const std::vector<v1::JournalRecord>& live);

  uint64_t last_seq() const { return last_seq_; }
  int64_t records_in_log() const { return records_in_log_; }

 private:
  Journal(std::string dir, int fd, uint64_t last_seq, int64_t records);

  std::string dir_;
  int fd_ = -1;
  uint64_t last_seq_ = 0;
  int64_t records_in_log_ = 0;
};

}  // namespace noctua

#endif  // NOCTUA_SERVER_COORDINATOR_JOURNAL_H_
