// noctua-localizer and `noctua localize` as a user runs them: health NOT_SERVING -> SERVING once
// the model is loaded, the receive limit derived from --max-image-mb, Prometheus metrics over
// HTTP, SIGHUP and ReloadModel (a broken checkpoint refused, the old model still serving), TLS
// with a token (never logged), SIGTERM; and the CLI giving the same pose locally and through
// the server.
#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "core/util/files.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "noctua/v1/localization.grpc.pb.h"
#include "tests/localize_service/test_pairs.h"

namespace noctua {
namespace {

const std::string kBin = NOCTUA_BIN_DIR;
const std::string kTestBin = NOCTUA_TEST_BIN_DIR;
// The test rig's settings, given to the server and the CLI alike.
const std::vector<std::string> kRigSettings = {"--set", "features.classical.sgbm.num_disparities=32",
                                               "--set", "ransac.inlier_threshold=0.3"};

std::string Temp(const std::string& name) {
  return ::testing::TempDir() + "/noctua_lbin_" + std::to_string(::getpid()) + "_" + name;
}

struct Result {
  int exit_code = -1;
  std::string output;
};

Result RunShell(const std::string& command) {
  Result r;
  FILE* p = ::popen((command + " 2>&1").c_str(), "r");
  if (!p) return r;
  std::array<char, 4096> buf{};
  size_t n;
  while ((n = std::fread(buf.data(), 1, buf.size(), p)) > 0) r.output.append(buf.data(), n);
  const int status = ::pclose(p);
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

std::string Join(const std::vector<std::string>& v) {
  std::string out;
  for (const std::string& s : v) out += " '" + s + "'";
  return out;
}

// noctua-localizer on port 0 with its log captured.
class LocalizerProcess {
 public:
  explicit LocalizerProcess(std::vector<std::string> args) {
    static int counter = 0;
    const std::string tag = std::to_string(counter++);
    port_file_ = Temp("port" + tag);
    metrics_file_ = Temp("mport" + tag);
    log_ = Temp("log" + tag);
    ::unlink(port_file_.c_str());
    ::unlink(metrics_file_.c_str());
    std::vector<std::string> argv = {kBin + "/noctua-localizer", "--listen", "127.0.0.1:0",
                                     "--port-file", port_file_, "--metrics-port", "0",
                                     "--metrics-port-file", metrics_file_};
    argv.insert(argv.end(), kRigSettings.begin(), kRigSettings.end());
    argv.insert(argv.end(), args.begin(), args.end());
    pid_ = ::fork();
    if (pid_ == 0) {
      const int fd = ::open(log_.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      ::dup2(fd, 1);
      ::dup2(fd, 2);
      std::vector<char*> c;
      for (std::string& a : argv) c.push_back(a.data());
      c.push_back(nullptr);
      ::execv(c[0], c.data());
      ::_exit(127);
    }
  }
  ~LocalizerProcess() {
    if (pid_ > 0) {
      ::kill(pid_, SIGKILL);
      ::waitpid(pid_, nullptr, 0);
    }
  }
  static int ReadPort(const std::string& file) {
    for (int i = 0; i < 600; ++i) {
      std::ifstream in(file);
      int port = 0;
      if (in >> port && port > 0) return port;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    return 0;
  }
  int port() { return port_ ? port_ : (port_ = ReadPort(port_file_)); }
  int metrics_port() { return ReadPort(metrics_file_); }
  std::string address() { return "127.0.0.1:" + std::to_string(port()); }
  std::string log() const { return ReadFileToString(log_).ok() ? *ReadFileToString(log_) : ""; }
  void Signal(int sig) { ::kill(pid_, sig); }
  // Resident memory of the server process in KiB (VmRSS of /proc), 0 if unreadable.
  int64_t RssKiB() const {
    std::ifstream in("/proc/" + std::to_string(pid_) + "/status");
    std::string line;
    while (std::getline(in, line)) {
      if (line.rfind("VmRSS:", 0) == 0) return std::stoll(line.substr(6));
    }
    return 0;
  }
  int Terminate(double timeout_s) {
    ::kill(pid_, SIGTERM);
    return WaitExit(timeout_s);
  }
  // The exit code once the process ends (-1 if not within the timeout or killed by a signal).
  int WaitExit(double timeout_s) {
    const auto deadline = std::chrono::steady_clock::now() +
                          std::chrono::milliseconds(static_cast<int64_t>(timeout_s * 1e3));
    while (std::chrono::steady_clock::now() < deadline) {
      int status = 0;
      if (::waitpid(pid_, &status, WNOHANG) == pid_) {
        pid_ = -1;
        return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return -1;
  }

 private:
  std::string port_file_, metrics_file_, log_;
  pid_t pid_ = -1;
  int port_ = 0;
};

std::shared_ptr<grpc::Channel> Plain(const std::string& address) {
  return grpc::CreateChannel(address, grpc::InsecureChannelCredentials());
}

grpc::health::v1::HealthCheckResponse::ServingStatus Health(const std::string& address,
                                                            const std::string& service) {
  auto stub = grpc::health::v1::Health::NewStub(Plain(address));
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  grpc::health::v1::HealthCheckRequest req;
  req.set_service(service);
  grpc::health::v1::HealthCheckResponse resp;
  grpc::Status s = stub->Check(&ctx, req, &resp);
  EXPECT_TRUE(s.ok()) << s.error_message();
  return resp.status();
}

// Waits until the server reports SERVING (the model loads after the port is bound).
bool WaitServing(const std::string& address) {
  for (int i = 0; i < 600; ++i) {
    if (Health(address, "") == grpc::health::v1::HealthCheckResponse::SERVING) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return false;
}

std::string HttpGet(int port, const std::string& path) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>(port));
  ::inet_pton(AF_INET, "127.0.0.1", &addr.sin_addr);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0) {
    ::close(fd);
    return "";
  }
  const std::string request = "GET " + path + " HTTP/1.0\r\n\r\n";
  ::send(fd, request.data(), request.size(), 0);
  std::string out;
  char buf[4096];
  ssize_t n;
  while ((n = ::recv(fd, buf, sizeof(buf), 0)) > 0) out.append(buf, static_cast<size_t>(n));
  ::close(fd);
  return out;
}

std::string PairDir() {
  static const std::string dir = [] {
    const std::string d = Temp("pair");
    Result r = RunShell(kTestBin + "/write_test_pair " + d);
    EXPECT_EQ(r.exit_code, 0) << r.output;
    return d;
  }();
  return dir;
}

std::string LocalizeArgs() {
  const std::string d = PairDir();
  return " --source-left " + d + "/source_left.png --source-right " + d +
         "/source_right.png --target-left " + d + "/target_left.png --target-right " + d +
         "/target_right.png --calib " + d + "/calibration.json";
}

std::vector<double> PoseOf(const std::string& json_text) {
  const nlohmann::json j = nlohmann::json::parse(json_text);
  return j.at("T_target_source").get<std::vector<double>>();
}

TEST(LocalizerBinaryTest, ServesAfterLoadingCountsRequestsAndStopsOnSigterm) {
  LocalizerProcess server({"--method", "sift", "--max-image-mb", "2", "--log-level", "info"});
  ASSERT_GT(server.port(), 0) << server.log();
  ASSERT_TRUE(WaitServing(server.address())) << server.log();
  EXPECT_EQ(Health(server.address(), "noctua.v1.Localization"),
            grpc::health::v1::HealthCheckResponse::SERVING);

  auto stub = v1::Localization::NewStub(Plain(server.address()));
  grpc::ClientContext info_ctx;
  v1::ModelInfo info;
  ASSERT_TRUE(stub->GetModelInfo(&info_ctx, {}, &info).ok());
  EXPECT_EQ(info.model_version(), "sift@builtin");
  // The receive limit follows --max-image-mb: four 2 MiB images plus 1 MiB.
  EXPECT_EQ(info.max_message_bytes(), 9 * 1048576);
  EXPECT_NE(server.log().find("max request message 9 MiB"), std::string::npos) << server.log();

  v1::LocalizePairResponse response;
  {
    grpc::ClientContext ctx;
    grpc::Status s = stub->LocalizePair(&ctx, testing::PngRequest(testing::MakeTestPair()), &response);
    ASSERT_TRUE(s.ok()) << s.error_message();
    EXPECT_EQ(response.outcome(), v1::OUTCOME_LOCALIZED);
  }
  {
    // A 10 MiB message is over the limit: refused by gRPC, and the server carries on.
    v1::LocalizePairRequest big = testing::PngRequest(testing::MakeTestPair());
    big.mutable_source()->mutable_left()->set_encoded(std::string(10 << 20, 'x'));
    grpc::ClientContext ctx;
    EXPECT_EQ(stub->LocalizePair(&ctx, big, &response).error_code(),
              grpc::StatusCode::RESOURCE_EXHAUSTED);
  }
  const int metrics_port = server.metrics_port();
  ASSERT_GT(metrics_port, 0);
  const std::string metrics = HttpGet(metrics_port, "/metrics");
  EXPECT_EQ(metrics.rfind("HTTP/1.0 200 OK", 0), 0u) << metrics;
  EXPECT_NE(metrics.find("noctua_localizer_requests_total{method=\"LocalizePair\",code=\"OK\"} 1"),
            std::string::npos)
      << metrics;
  EXPECT_NE(metrics.find("noctua_localizer_model_loads_total{result=\"ok\"} 1"), std::string::npos);

  // SIGHUP reloads the served spec.
  server.Signal(SIGHUP);
  bool reloaded = false;
  for (int i = 0; i < 200 && !reloaded; ++i) {
    reloaded = HttpGet(metrics_port, "/metrics")
                   .find("noctua_localizer_model_loads_total{result=\"ok\"} 2") != std::string::npos;
    if (!reloaded) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  EXPECT_TRUE(reloaded) << server.log();
  EXPECT_EQ(server.Terminate(30), 0) << server.log();
  EXPECT_NE(server.log().find("received SIGTERM"), std::string::npos);
}

// A bounded load test on loopback: waves of 48 concurrent LocalizePair calls against two
// workers and a queue of 8. Every answer is OK (localized) or RESOURCE_EXHAUSTED (the queue
// full), never another error; the server answers a call after each wave; and its resident
// memory after the last wave is within a bound of what it was after the first (what the
// waves leave behind does not accumulate).
TEST(LocalizerBinaryTest, ConcurrentLoadGetsAnswersOrResourceExhaustedWithBoundedMemory) {
  LocalizerProcess server({"--method", "sift", "--workers", "2", "--queue-size", "8",
                           "--log-level", "warn"});
  ASSERT_GT(server.port(), 0) << server.log();
  ASSERT_TRUE(WaitServing(server.address())) << server.log();
  const v1::LocalizePairRequest request = testing::PngRequest(testing::MakeTestPair());
  auto channel = Plain(server.address());
  auto wave = [&](int* ok, int* exhausted) {
    std::vector<grpc::StatusCode> codes(48, grpc::StatusCode::UNKNOWN);
    std::vector<std::thread> threads;
    for (size_t i = 0; i < codes.size(); ++i) {
      threads.emplace_back([&, i] {
        auto stub = v1::Localization::NewStub(channel);
        grpc::ClientContext ctx;
        ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(120));
        v1::LocalizePairResponse response;
        grpc::Status st = stub->LocalizePair(&ctx, request, &response);
        codes[i] = st.ok() && response.outcome() != v1::OUTCOME_LOCALIZED
                       ? grpc::StatusCode::DATA_LOSS  // answered, but not localized: counted apart
                       : st.error_code();
      });
    }
    for (std::thread& t : threads) t.join();
    for (grpc::StatusCode c : codes) {
      if (c == grpc::StatusCode::OK) ++*ok;
      else if (c == grpc::StatusCode::RESOURCE_EXHAUSTED) ++*exhausted;
      else ADD_FAILURE() << "a call answered " << static_cast<int>(c);
    }
  };
  int ok = 0, exhausted = 0;
  int64_t rss_first = 0;
  for (int w = 0; w < 4; ++w) {
    wave(&ok, &exhausted);
    if (w == 0) rss_first = server.RssKiB();
    grpc::ClientContext ctx;
    v1::LocalizePairResponse response;
    ASSERT_TRUE(v1::Localization::NewStub(channel)->LocalizePair(&ctx, request, &response).ok())
        << "no answer after wave " << w;
  }
  const int64_t rss_last = server.RssKiB();
  std::printf("load: %d OK, %d RESOURCE_EXHAUSTED of %d calls; RSS %lld KiB after the first "
              "wave, %lld after the last\n",
              ok, exhausted, 4 * 48, static_cast<long long>(rss_first),
              static_cast<long long>(rss_last));
  EXPECT_GE(ok, 4 * 10);  // at least the two workers and the queue of each wave
  EXPECT_GT(exhausted, 0);  // the queue bound was reached
  ASSERT_GT(rss_first, 0);
  EXPECT_LT(rss_last, rss_first + rss_first / 4 + 32 * 1024);
  EXPECT_EQ(server.Terminate(30), 0) << server.log();
}

// SIGTERM while the only worker computes a request that would run for minutes (ten million
// RANSAC hypotheses, no --max-request-seconds): gRPC cancels the call once the 1 s grace has
// passed, the pipeline stops at its next check, and the server exits 0 within seconds.
TEST(LocalizerBinaryTest, SigtermDuringALongRequestHonoursTheShutdownGrace) {
  LocalizerProcess server({"--method", "sift", "--workers", "1", "--shutdown-grace", "1",
                           "--max-request-seconds", "0", "--max-ransac-iterations", "10000000",
                           "--log-level", "info"});
  ASSERT_GT(server.port(), 0) << server.log();
  ASSERT_TRUE(WaitServing(server.address())) << server.log();
  auto stub = v1::Localization::NewStub(Plain(server.address()));
  v1::LocalizePairRequest endless = testing::PngRequest(testing::MakeTestPair());
  endless.mutable_ransac()->mutable_iterations()->set_value(10000000);
  endless.mutable_ransac()->mutable_adaptive()->set_value(false);
  endless.mutable_ransac()->mutable_early_exit_ratio()->set_value(1.0);
  grpc::Status status;
  std::thread client([&] {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(600));
    v1::LocalizePairResponse response;
    status = stub->LocalizePair(&ctx, endless, &response);
  });
  // In RANSAC by now: decoding, disparity and features of a test pair take milliseconds.
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_EQ(server.Terminate(20), 0) << server.log();
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  client.join();
  EXPECT_FALSE(status.ok());
  // The grace plus the stop at the next check; without cooperative cancellation the
  // process would wait for the whole computation (minutes) and Terminate would time out.
  EXPECT_LT(seconds, 10) << server.log();
  EXPECT_NE(server.log().find("received SIGTERM"), std::string::npos);
}

TEST(LocalizerBinaryTest, WithoutAMethodItIsNotServing) {
  LocalizerProcess server({"--log-level", "warn"});
  ASSERT_GT(server.port(), 0) << server.log();
  EXPECT_EQ(Health(server.address(), ""), grpc::health::v1::HealthCheckResponse::NOT_SERVING);
  auto stub = v1::Localization::NewStub(Plain(server.address()));
  grpc::ClientContext ctx;
  v1::LocalizePairResponse response;
  EXPECT_EQ(stub->LocalizePair(&ctx, testing::PngRequest(testing::MakeTestPair()), &response)
                .error_code(),
            grpc::StatusCode::UNAVAILABLE);
  EXPECT_EQ(server.Terminate(30), 0);
  // A broken startup model is a startup error.
  LocalizerProcess broken({"--method", "featnet", "--checkpoint", Temp("missing.ckpt")});
  EXPECT_EQ(broken.WaitExit(60), 1);
  EXPECT_NE(broken.log().find("missing.ckpt"), std::string::npos) << broken.log();
}

TEST(LocalizerBinaryTest, TheCliGivesTheSamePoseLocallyAndThroughTheServer) {
  LocalizerProcess server({"--method", "sift", "--log-level", "warn"});
  ASSERT_GT(server.port(), 0);
  ASSERT_TRUE(WaitServing(server.address())) << server.log();
  const std::string cli = kBin + "/noctua --log-level warn" + Join(kRigSettings) + " localize";
  Result local = RunShell(cli + LocalizeArgs() + " --method sift --json");
  ASSERT_EQ(local.exit_code, 0) << local.output;
  Result remote = RunShell(cli + LocalizeArgs() + " --method sift --json --server " + server.address());
  ASSERT_EQ(remote.exit_code, 0) << remote.output;
  const std::vector<double> a = PoseOf(local.output), b = PoseOf(remote.output);
  ASSERT_EQ(a.size(), 16u);
  ASSERT_EQ(b.size(), 16u);
  for (int i = 0; i < 16; ++i) EXPECT_NEAR(a[i], b[i], 1e-9) << i;
  const nlohmann::json lj = nlohmann::json::parse(local.output);
  const nlohmann::json rj = nlohmann::json::parse(remote.output);
  EXPECT_EQ(lj["outcome"], "localized");
  EXPECT_EQ(lj["inliers"], rj["inliers"]);
  EXPECT_GT(lj["inliers"].get<int>(), 10);
  // And the pose is the true one (the pair's ground truth) to a few centimetres.
  const std::vector<double> truth =
      PoseOf(*ReadFileToString(PairDir() + "/truth.json"));
  for (int i : {3, 7, 11}) EXPECT_NEAR(a[i], truth[i], 0.05) << i;

  Result text = RunShell(cli + LocalizeArgs() + " --fu 100 --fv 100 --cu 63.5 --cv 47.5 --baseline 0.4"
                    " --method sift --server " + server.address());
  EXPECT_NE(text.exit_code, 0) << "--calib and --fu together must be refused";
  std::string flags = LocalizeArgs();
  flags = flags.substr(0, flags.find(" --calib"));
  text = RunShell(cli + flags + " --fu 100 --fv 100 --cu 63.5 --cv 47.5 --baseline 0.4 --server " +
             server.address());
  ASSERT_EQ(text.exit_code, 0) << text.output;
  EXPECT_NE(text.output.find("outcome: localized ("), std::string::npos) << text.output;
  EXPECT_NE(text.output.find("T_target_source"), std::string::npos);
  Result bad = RunShell(cli + flags + " --fu 100 --fv 100 --cu 63.5 --cv 47.5 --baseline -1 --method sift");
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_NE(bad.output.find("--baseline: must be finite and > 0"), std::string::npos) << bad.output;
  EXPECT_EQ(server.Terminate(30), 0);
}

TEST(LocalizerBinaryTest, TlsAndTokenAreEnforcedAndTheTokenIsNeverLogged) {
  const std::string dir = Temp("tls");
  ASSERT_TRUE(MakeDirectories(dir).ok());
  Result cert = RunShell("openssl req -x509 -newkey rsa:2048 -nodes -days 1 -subj /CN=localhost "
                    "-addext subjectAltName=DNS:localhost,IP:127.0.0.1 -keyout " +
                    dir + "/key.pem -out " + dir + "/cert.pem");
  ASSERT_EQ(cert.exit_code, 0) << cert.output;
  const std::string token = "tok-8d1f0e2a77", admin = "adm-41c09e6b3d";
  ASSERT_TRUE(WriteFileAtomic(dir + "/token", token + "\n").ok());
  ASSERT_TRUE(WriteFileAtomic(dir + "/admin-token", admin + "\n").ok());
  LocalizerProcess server({"--method", "sift", "--tls-cert", dir + "/cert.pem", "--tls-key",
                    dir + "/key.pem", "--token-file", dir + "/token", "--admin-token-file",
                    dir + "/admin-token", "--model-dir", dir, "--log-level", "debug"});
  ASSERT_GT(server.port(), 0) << server.log();
  const std::string cli = kBin + "/noctua --log-level warn" + Join(kRigSettings) + " localize" +
                          LocalizeArgs() + " --json --server " + server.address();
  Result ok;
  for (int i = 0; i < 100; ++i) {  // until the model is loaded
    ok = RunShell(cli + " --tls-ca " + dir + "/cert.pem --token-file " + dir + "/token");
    if (ok.exit_code == 0 || ok.output.find("UNAVAILABLE") == std::string::npos) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  ASSERT_EQ(ok.exit_code, 0) << ok.output << server.log();
  EXPECT_EQ(nlohmann::json::parse(ok.output)["outcome"], "localized");

  Result no_token = RunShell(cli + " --tls-ca " + dir + "/cert.pem");
  EXPECT_NE(no_token.exit_code, 0);
  EXPECT_NE(no_token.output.find("UNAUTHENTICATED"), std::string::npos) << no_token.output;
  ASSERT_TRUE(WriteFileAtomic(dir + "/wrong", "tok-wrong\n").ok());
  Result wrong = RunShell(cli + " --tls-ca " + dir + "/cert.pem --token-file " + dir + "/wrong");
  EXPECT_NE(wrong.output.find("UNAUTHENTICATED"), std::string::npos) << wrong.output;
  Result plaintext = RunShell(cli + " --token-file " + dir + "/token");
  EXPECT_NE(plaintext.exit_code, 0);
  EXPECT_NE(plaintext.output.find("UNAVAILABLE"), std::string::npos) << plaintext.output;

  // ReloadModel with the admin token (the robots' is PERMISSION_DENIED): a broken checkpoint
  // is refused and sift keeps serving.
  grpc::SslCredentialsOptions ssl;
  ssl.pem_root_certs = *ReadFileToString(dir + "/cert.pem");
  auto stub = v1::Localization::NewStub(
      grpc::CreateChannel(server.address(), grpc::SslCredentials(ssl)));
  ASSERT_TRUE(WriteFileAtomic(dir + "/broken.ckpt", "NOCTUACK but truncated").ok());
  v1::ReloadModelRequest reload;
  reload.set_method("featnet");
  reload.set_checkpoint(dir + "/broken.ckpt");
  v1::ReloadModelResponse reload_response;
  grpc::ClientContext robot_ctx;
  robot_ctx.AddMetadata("authorization", "Bearer " + token);
  EXPECT_EQ(stub->ReloadModel(&robot_ctx, reload, &reload_response).error_code(),
            grpc::StatusCode::PERMISSION_DENIED);
  grpc::ClientContext reload_ctx;
  reload_ctx.AddMetadata("authorization", "Bearer " + admin);
  grpc::Status s = stub->ReloadModel(&reload_ctx, reload, &reload_response);
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.error_message().find("broken.ckpt"), std::string::npos) << s.error_message();
  Result still = RunShell(cli + " --tls-ca " + dir + "/cert.pem --token-file " + dir + "/token");
  ASSERT_EQ(still.exit_code, 0) << still.output;
  EXPECT_EQ(nlohmann::json::parse(still.output)["model_version"], "sift@builtin");
  EXPECT_EQ(PoseOf(still.output), PoseOf(ok.output));

  EXPECT_EQ(server.Terminate(30), 0);
  const std::string log = server.log();
  EXPECT_NE(log.find("token required"), std::string::npos) << log;
  EXPECT_NE(log.find("model load refused"), std::string::npos) << log;
  EXPECT_NE(log.find("ReloadModel with the admin token"), std::string::npos) << log;
  EXPECT_EQ(log.find(token), std::string::npos) << "the token leaked into the log";
  EXPECT_EQ(log.find(admin), std::string::npos) << "the admin token leaked into the log";
}

}  // namespace
}  // namespace noctua
