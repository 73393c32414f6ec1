// The coordinator's journal: records survive reopening, a torn final record is dropped,
// damage in the middle (a bad frame, an overrunning length, a sequence gap) is refused or
// salvaged on request, a failed append leaves nothing, and compaction neither loses nor
// repeats records.
#include "server/coordinator/journal.h"

#include <fcntl.h>
#include <sys/resource.h>
#include <unistd.h>

#include <csignal>

#include <filesystem>

#include <gtest/gtest.h>

#include "core/util/files.h"

namespace noctua {
namespace {

std::string TestDir(const std::string& name) {
  const std::string dir = ::testing::TempDir() + "/noctua_journal_" + std::to_string(::getpid()) + "_" + name;
  std::filesystem::remove_all(dir);
  return dir;
}

v1::JournalRecord Commit(const std::string& job, int64_t step) {
  v1::JournalRecord r;
  r.set_job_id(job);
  r.mutable_committed()->set_global_step(step);
  r.mutable_committed()->set_path("/ck/" + std::to_string(step));
  return r;
}

TEST(JournalTest, RecordsSurviveReopening) {
  const std::string dir = TestDir("reopen");
  std::vector<v1::JournalRecord> replay;
  {
    auto j = Journal::Open(dir, &replay);
    ASSERT_TRUE(j.ok()) << j.status();
    EXPECT_TRUE(replay.empty());
    for (int i = 1; i <= 5; ++i) {
      v1::JournalRecord r = Commit("job-1", i);
      ASSERT_TRUE((*j)->Append(&r).ok());
      EXPECT_EQ(r.seq(), static_cast<uint64_t>(i));
    }
  }
  auto j = Journal::Open(dir, &replay);
  ASSERT_TRUE(j.ok());
  ASSERT_EQ(replay.size(), 5u);
  for (int i = 0; i < 5; ++i) EXPECT_EQ(replay[i].committed().global_step(), i + 1);
  v1::JournalRecord r = Commit("job-1", 6);
  ASSERT_TRUE((*j)->Append(&r).ok());
  EXPECT_EQ(r.seq(), 6u);  // numbering continues
}

TEST(JournalTest, TornFinalRecordIsDroppedAndAppendingContinues) {
  const std::string dir = TestDir("torn");
  std::vector<v1::JournalRecord> replay;
  {
    auto j = Journal::Open(dir, &replay);
    for (int i = 1; i <= 3; ++i) {
      v1::JournalRecord r = Commit("job-1", i);
      ASSERT_TRUE((*j)->Append(&r).ok());
    }
  }
  // A crash mid-append: cut the last record short by 3 bytes.
  const std::string log = dir + "/journal.log";
  auto bytes = ReadFileToString(log);
  ASSERT_TRUE(bytes.ok());
  ASSERT_EQ(::truncate(log.c_str(), static_cast<off_t>(bytes->size() - 3)), 0);
  {
    auto j = Journal::Open(dir, &replay);
    ASSERT_TRUE(j.ok()) << j.status();
    ASSERT_EQ(replay.size(), 2u);
    v1::JournalRecord r = Commit("job-1", 33);
    ASSERT_TRUE((*j)->Append(&r).ok());
    EXPECT_EQ(r.seq(), 3u);
  }
  auto j = Journal::Open(dir, &replay);
  ASSERT_EQ(replay.size(), 3u);
  EXPECT_EQ(replay[2].committed().global_step(), 33);
}

TEST(JournalTest, DamageBeforeTheEndIsDataLoss) {
  const std::string dir = TestDir("damage");
  std::vector<v1::JournalRecord> replay;
  {
    auto j = Journal::Open(dir, &replay);
    for (int i = 1; i <= 3; ++i) {
      v1::JournalRecord r = Commit("job-1", i);
      ASSERT_TRUE((*j)->Append(&r).ok());
    }
  }
  const std::string log = dir + "/journal.log";
  const int fd = ::open(log.c_str(), O_WRONLY);
  ASSERT_GE(fd, 0);
  ASSERT_EQ(::pwrite(fd, "\xff", 1, 12), 1);  // inside the first record's body
  ::close(fd);
  auto j = Journal::Open(dir, &replay);
  ASSERT_FALSE(j.ok());
  EXPECT_EQ(j.status().code(), StatusCode::kDataLoss);
  EXPECT_NE(j.status().message().find("journal.log"), std::string::npos);
}

// Three records, then the journal closed; returns the log's path.
std::string ThreeRecords(const std::string& dir) {
  std::vector<v1::JournalRecord> replay;
  auto j = Journal::Open(dir, &replay);
  EXPECT_TRUE(j.ok()) << j.status();
  for (int i = 1; i <= 3; ++i) {
    v1::JournalRecord r = Commit("job-1", i);
    EXPECT_TRUE((*j)->Append(&r).ok());
  }
  return dir + "/journal.log";
}

// The little-endian u32 at `at` of `data` (a frame's length field).
uint32_t U32At(const std::string& data, size_t at) {
  uint32_t v = 0;
  for (int i = 0; i < 4; ++i) v |= static_cast<uint32_t>(static_cast<unsigned char>(data[at + i])) << (8 * i);
  return v;
}

void PutU32At(const std::string& path, off_t at, uint32_t v) {
  unsigned char b[4];
  for (int i = 0; i < 4; ++i) b[i] = static_cast<unsigned char>((v >> (8 * i)) & 0xff);
  const int fd = ::open(path.c_str(), O_WRONLY);
  ASSERT_GE(fd, 0);
  ASSERT_EQ(::pwrite(fd, b, 4, at), 4);
  ::close(fd);
}

TEST(JournalTest, ALengthFieldThatOverrunsTheFileIsDamageNotATornAppend) {
  const std::string dir = TestDir("length");
  const std::string log = ThreeRecords(dir);
  // The first record's length now claims more than the file holds; two whole records follow.
  PutU32At(log, 0, 1000);
  const std::string damaged = *ReadFileToString(log);
  std::vector<v1::JournalRecord> replay;
  auto j = Journal::Open(dir, &replay);
  ASSERT_FALSE(j.ok());
  EXPECT_EQ(j.status().code(), StatusCode::kDataLoss);
  EXPECT_NE(j.status().message().find("byte 0"), std::string::npos) << j.status();
  EXPECT_NE(j.status().message().find("--salvage-journal"), std::string::npos) << j.status();
  EXPECT_EQ(*ReadFileToString(log), damaged);  // refused, not truncated as a torn append
}

TEST(JournalTest, SalvageKeepsTheWholeRecordsBeforeTheDamageAndSetsTheFileAside) {
  const std::string dir = TestDir("salvage");
  const std::string log = ThreeRecords(dir);
  const std::string before = *ReadFileToString(log);
  PutU32At(log, 8 + U32At(before, 0), 0x7fffffff);  // the second record's length
  std::vector<v1::JournalRecord> replay;
  ASSERT_EQ(Journal::Open(dir, &replay).status().code(), StatusCode::kDataLoss);
  auto j = Journal::Open(dir, &replay, JournalOpenOptions{/*salvage=*/true});
  ASSERT_TRUE(j.ok()) << j.status();
  ASSERT_EQ(replay.size(), 1u);
  EXPECT_EQ(replay[0].committed().global_step(), 1);
  v1::JournalRecord r = Commit("job-1", 22);
  ASSERT_TRUE((*j)->Append(&r).ok());
  EXPECT_EQ(r.seq(), 2u);
  int aside = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir)) {
    if (e.path().filename().string().rfind("journal.log.damaged-", 0) == 0) {
      ++aside;
      EXPECT_EQ(std::filesystem::file_size(e.path()), before.size());
    }
  }
  EXPECT_EQ(aside, 1);
  j->reset();
  auto again = Journal::Open(dir, &replay);  // clean now, without salvage
  ASSERT_TRUE(again.ok()) << again.status();
  ASSERT_EQ(replay.size(), 2u);
  EXPECT_EQ(replay[1].committed().global_step(), 22);
}

TEST(JournalTest, AGapInTheSequenceNumbersIsDamage) {
  const std::string dir = TestDir("gap");
  const std::string log = ThreeRecords(dir);
  // Cut the middle record out: frames stay whole, but seq jumps from 1 to 3.
  const std::string data = *ReadFileToString(log);
  const size_t second = 8 + U32At(data, 0), third = second + 8 + U32At(data, second);
  ASSERT_TRUE(WriteFileAtomic(log, data.substr(0, second) + data.substr(third)).ok());
  std::vector<v1::JournalRecord> replay;
  auto j = Journal::Open(dir, &replay);
  ASSERT_FALSE(j.ok());
  EXPECT_EQ(j.status().code(), StatusCode::kDataLoss);
  EXPECT_NE(j.status().message().find("records are missing"), std::string::npos) << j.status();
}

TEST(JournalTest, RecordsOverTheReplayLimitAreRefusedUnwritten) {
  const std::string dir = TestDir("big");
  std::vector<v1::JournalRecord> replay;
  auto j = Journal::Open(dir, &replay);
  ASSERT_TRUE(j.ok());
  v1::JournalRecord big = Commit("job-1", 1);
  big.mutable_committed()->set_path(std::string(Journal::kMaxRecordBytes, 'p'));
  EXPECT_EQ((*j)->Append(&big).code(), StatusCode::kResourceExhausted);
  v1::JournalRecord r = Commit("job-1", 2);
  ASSERT_TRUE((*j)->Append(&r).ok());
  EXPECT_EQ(r.seq(), 1u);
  j->reset();
  ASSERT_TRUE(Journal::Open(dir, &replay).ok());
  ASSERT_EQ(replay.size(), 1u);
}

TEST(JournalTest, AFailedAppendLeavesNothingBehind) {
  const std::string dir = TestDir("partial");
  std::vector<v1::JournalRecord> replay;
  auto j = Journal::Open(dir, &replay);
  ASSERT_TRUE(j.ok());
  v1::JournalRecord r1 = Commit("job-1", 1);
  ASSERT_TRUE((*j)->Append(&r1).ok());
  const off_t size = static_cast<off_t>(std::filesystem::file_size(dir + "/journal.log"));
  // A file-size limit 10 bytes past the end: the next write stops part-way (EFBIG).
  struct rlimit old {};
  ASSERT_EQ(::getrlimit(RLIMIT_FSIZE, &old), 0);
  auto old_handler = std::signal(SIGXFSZ, SIG_IGN);
  struct rlimit low = old;
  low.rlim_cur = static_cast<rlim_t>(size + 10);
  ASSERT_EQ(::setrlimit(RLIMIT_FSIZE, &low), 0);
  v1::JournalRecord r2 = Commit("job-1", 2);
  const Status failed = (*j)->Append(&r2);
  ASSERT_EQ(::setrlimit(RLIMIT_FSIZE, &old), 0);
  std::signal(SIGXFSZ, old_handler);
  ASSERT_FALSE(failed.ok());
  EXPECT_EQ(static_cast<off_t>(std::filesystem::file_size(dir + "/journal.log")), size);
  v1::JournalRecord r3 = Commit("job-1", 3);
  ASSERT_TRUE((*j)->Append(&r3).ok());
  EXPECT_EQ(r3.seq(), 2u);  // the failed record took no number
  j->reset();
  auto again = Journal::Open(dir, &replay);
  ASSERT_TRUE(again.ok()) << again.status();
  ASSERT_EQ(replay.size(), 2u);
  EXPECT_EQ(replay[1].committed().global_step(), 3);
}

TEST(JournalTest, CompactionKeepsTheLiveRecordsOnly) {
  const std::string dir = TestDir("compact");
  std::vector<v1::JournalRecord> replay;
  std::vector<v1::JournalRecord> live;
  {
    auto j = Journal::Open(dir, &replay);
    for (int i = 1; i <= 10; ++i) {
      v1::JournalRecord r = Commit("job-1", i);
      ASSERT_TRUE((*j)->Append(&r).ok());
      if (i >= 9) live.push_back(r);
    }
    ASSERT_TRUE((*j)->Compact(live).ok());
    EXPECT_EQ((*j)->records_in_log(), 0);
    v1::JournalRecord r = Commit("job-1", 11);
    ASSERT_TRUE((*j)->Append(&r).ok());
    EXPECT_EQ(r.seq(), 11u);
  }
  auto j = Journal::Open(dir, &replay);
  ASSERT_TRUE(j.ok());
  ASSERT_EQ(replay.size(), 3u);
  EXPECT_EQ(replay[0].committed().global_step(), 9);
  EXPECT_EQ(replay[2].committed().global_step(), 11);
}

TEST(JournalTest, CrashBetweenSnapshotAndTruncationAppliesNothingTwice) {
  const std::string dir = TestDir("snapcrash");
  std::vector<v1::JournalRecord> replay;
  std::string log_before;
  {
    auto j = Journal::Open(dir, &replay);
    std::vector<v1::JournalRecord> all;
    for (int i = 1; i <= 4; ++i) {
      v1::JournalRecord r = Commit("job-1", i);
      ASSERT_TRUE((*j)->Append(&r).ok());
      all.push_back(r);
    }
    log_before = *ReadFileToString(dir + "/journal.log");
    ASSERT_TRUE((*j)->Compact(all).ok());
  }
  // Simulate the crash: the snapshot was written but the log never emptied.
  ASSERT_TRUE(WriteFileAtomic(dir + "/journal.log", log_before).ok());
  auto j = Journal::Open(dir, &replay);
  ASSERT_TRUE(j.ok());
  ASSERT_EQ(replay.size(), 4u);
  for (int i = 0; i < 4; ++i) EXPECT_EQ(replay[i].seq(), static_cast<uint64_t>(i + 1));
}

}  // namespace
}  // namespace noctua
