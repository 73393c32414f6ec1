// The coordinator's journal: records survive reopening, a torn final record is dropped,
// damage in the middle is refused, and compaction neither loses nor repeats records.
#include "server/coordinator/journal.h"

#include <fcntl.h>
#include <unistd.h>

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
