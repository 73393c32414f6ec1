// rpc/tls.h: which flag a bad TLS setting is blamed on, and when a client talks TLS. A TLS
// handshake end to end: tests/dist/coordinator_rpc_test.cc.
#include "rpc/tls.h"

#include <filesystem>

#include <gtest/gtest.h>

#include "core/util/files.h"

namespace noctua {
namespace {

void ExpectNames(const Status& s, const std::string& flag) {
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument) << s;
  EXPECT_NE(s.message().find(flag), std::string::npos) << s;
}

TEST(TlsTest, ServerCredentialsNeedBothFilesAndNameTheMissingOne) {
  EXPECT_TRUE(MakeServerCredentials(TlsFlags{}).ok());  // plaintext
  TlsFlags only_cert;
  only_cert.cert = "/nonexistent/cert.pem";
  ExpectNames(MakeServerCredentials(only_cert).status(), "--tls-key");
  TlsFlags only_key;
  only_key.key = "/nonexistent/key.pem";
  ExpectNames(MakeServerCredentials(only_key).status(), "--tls-cert");
  TlsFlags unreadable;
  unreadable.cert = "/nonexistent/cert.pem";
  unreadable.key = "/nonexistent/key.pem";
  ExpectNames(MakeServerCredentials(unreadable).status(), "--tls-cert");
}

TEST(TlsTest, AClientTalksTlsWithARootFileOrTheSystemRoots) {
  StatusOr<ClientTls> plain = LoadClientTls(TlsFlags{});
  ASSERT_TRUE(plain.ok());
  EXPECT_FALSE(plain->enabled);

  TlsFlags system;
  system.system_roots = true;
  system.server_name = "localizer.example";
  StatusOr<ClientTls> s = LoadClientTls(system);
  ASSERT_TRUE(s.ok());
  EXPECT_TRUE(s->enabled);
  EXPECT_TRUE(s->root_pem.empty());
  EXPECT_EQ(s->server_name, "localizer.example");

  const std::string d = ::testing::TempDir() + "/rpc_tls";
  std::filesystem::create_directories(d);
  ASSERT_TRUE(WriteFileAtomic(d + "/ca.pem", "-----BEGIN CERTIFICATE-----\n").ok());
  TlsFlags ca;
  ca.ca = d + "/ca.pem";
  StatusOr<ClientTls> c = LoadClientTls(ca);
  ASSERT_TRUE(c.ok());
  EXPECT_TRUE(c->enabled);
  EXPECT_EQ(c->root_pem, "-----BEGIN CERTIFICATE-----\n");

  TlsFlags missing;
  missing.ca = d + "/nope.pem";
  ExpectNames(LoadClientTls(missing).status(), "--tls-ca");
  ExpectNames(MakeChannel("127.0.0.1:1", missing).status(), "--tls-ca");
}

}  // namespace
}  // namespace noctua
