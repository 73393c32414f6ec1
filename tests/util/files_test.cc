#include "core/util/files.h"

#include <unistd.h>

#include <filesystem>

#include <gtest/gtest.h>

namespace noctua {
namespace {

std::string TempDir() {
  std::string dir = ::testing::TempDir() + "/noctua_files_" + std::to_string(::getpid());
  EXPECT_TRUE(MakeDirectories(dir).ok());
  return dir;
}

TEST(FilesTest, AtomicWriteReplacesWholeFile) {
  const std::string dir = TempDir();
  const std::string path = dir + "/a.txt";
  ASSERT_TRUE(WriteFileAtomic(path, "first version, long").ok());
  ASSERT_TRUE(WriteFileAtomic(path, "second").ok());
  StatusOr<std::string> back = ReadFileToString(path);
  ASSERT_TRUE(back.ok());
  EXPECT_EQ(*back, "second");
  // No temporary files are left behind.
  int entries = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir)) {
    (void)e;
    ++entries;
  }
  EXPECT_EQ(entries, 1);
  std::filesystem::remove_all(dir);
}

TEST(FilesTest, BinaryDataRoundTrips) {
  const std::string dir = TempDir();
  std::string data(100000, '\0');
  for (size_t i = 0; i < data.size(); ++i) data[i] = static_cast<char>(i * 31 % 251);
  ASSERT_TRUE(WriteFileAtomic(dir + "/b.bin", data).ok());
  EXPECT_EQ(*ReadFileToString(dir + "/b.bin"), data);
  std::filesystem::remove_all(dir);
}

TEST(FilesTest, ErrorsNameThePath) {
  StatusOr<std::string> missing = ReadFileToString("/nonexistent/noctua/x.json");
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);
  EXPECT_NE(missing.status().message().find("/nonexistent/noctua/x.json"), std::string::npos);
  Status s = WriteFileAtomic("/nonexistent/noctua/x.json", "x");
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find("/nonexistent/noctua/x.json"), std::string::npos);
  EXPECT_FALSE(ReadFileToString("/").ok());  // a directory
}

}  // namespace
}  // namespace noctua
