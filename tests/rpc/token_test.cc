// rpc/token.h: reading, making and comparing the shared token. The check on a live call is
// exercised through both servers (tests/dist/coordinator_rpc_test.cc,
// tests/localize_service/localizer_binary_test.cc).
#include "rpc/token.h"

#include <sys/stat.h>

#include <cctype>
#include <cstdlib>
#include <filesystem>
#include <string>

#include <gtest/gtest.h>

#include "core/util/files.h"

namespace noctua {
namespace {

std::string TempDir(const std::string& name) {
  const std::string d = ::testing::TempDir() + "/rpc_token_" + name;
  std::filesystem::remove_all(d);
  std::filesystem::create_directories(d);
  return d;
}

TEST(ConstantTimeEqualsTest, EqualOnlyForTheSameBytes) {
  EXPECT_TRUE(ConstantTimeEquals("", ""));
  EXPECT_TRUE(ConstantTimeEquals("abc", "abc"));
  EXPECT_FALSE(ConstantTimeEquals("abc", "abd"));
  EXPECT_FALSE(ConstantTimeEquals("abc", "ab"));   // a prefix
  EXPECT_FALSE(ConstantTimeEquals("ab", "abc"));
  EXPECT_FALSE(ConstantTimeEquals("", "a"));
  EXPECT_FALSE(ConstantTimeEquals(std::string("a\0b", 3), std::string("a\0c", 3)));
}

TEST(LoadTokenTest, TrimsTheFileAndNamesTheFlagWhenItCannotBeUsed) {
  const std::string d = TempDir("load");
  ASSERT_TRUE(WriteFileAtomic(d + "/t", "  s3cret-value \n\n").ok());
  StatusOr<std::string> t = LoadToken(d + "/t");
  ASSERT_TRUE(t.ok()) << t.status();
  EXPECT_EQ(*t, "s3cret-value");

  ASSERT_TRUE(WriteFileAtomic(d + "/blank", " \n\t\n").ok());
  StatusOr<std::string> blank = LoadToken(d + "/blank");
  ASSERT_FALSE(blank.ok());
  EXPECT_EQ(blank.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(blank.status().message().find("--token-file"), std::string::npos) << blank.status();

  StatusOr<std::string> missing = LoadToken(d + "/nope");
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(missing.status().message().find("--token-file"), std::string::npos);

  // No path: the environment, or no token at all.
  ::setenv(kTokenEnvVar, " from-env\n", 1);
  StatusOr<std::string> env = LoadToken("");
  ::unsetenv(kTokenEnvVar);
  ASSERT_TRUE(env.ok());
  EXPECT_EQ(*env, "from-env");
  StatusOr<std::string> none = LoadToken("");
  ASSERT_TRUE(none.ok());
  EXPECT_EQ(*none, "");

  // A checker needs a file that holds a token.
  EXPECT_FALSE(TokenChecker::FromFile("").ok());
  EXPECT_FALSE(TokenChecker::FromFile(d + "/blank").ok());
  StatusOr<TokenChecker> checker = TokenChecker::FromFile(d + "/t");
  ASSERT_TRUE(checker.ok());
  EXPECT_TRUE(checker->enabled());
  EXPECT_FALSE(TokenChecker().enabled());
}

TEST(LoadOrCreateTokenFileTest, CreatesAPrivateRandomTokenOnceAndThenReadsIt) {
  const std::string d = TempDir("create");
  StatusOr<std::string> first = LoadOrCreateTokenFile(d + "/token");
  ASSERT_TRUE(first.ok()) << first.status();
  ASSERT_EQ(first->size(), 64u);
  for (char c : *first) EXPECT_TRUE(std::isxdigit(static_cast<unsigned char>(c))) << *first;
  struct stat st;
  ASSERT_EQ(::stat((d + "/token").c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0600u);
  StatusOr<std::string> again = LoadOrCreateTokenFile(d + "/token");
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(*again, *first);
  StatusOr<std::string> other = GenerateToken();
  ASSERT_TRUE(other.ok());
  EXPECT_NE(*other, *first);
}

}  // namespace
}  // namespace noctua
