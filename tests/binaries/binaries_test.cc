// The four binaries as a user meets them: --help documents every flag, bad input exits
// non-zero with a message naming the problem, the servers answer grpc.health.v1 on port 0
// and stop cleanly on SIGTERM.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include "core/config/config.h"
#include "core/util/files.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "noctua/v1/jobs.grpc.pb.h"

namespace noctua {
namespace {

const std::string kBin = NOCTUA_BIN_DIR;

struct Result {
  int exit_code = -1;
  std::string output;  // stdout and stderr together
};

Result RunCommand(const std::string& args) {
  Result r;
  FILE* p = ::popen((args + " 2>&1").c_str(), "r");
  if (!p) return r;
  std::array<char, 4096> buf{};
  size_t n;
  while ((n = std::fread(buf.data(), 1, buf.size(), p)) > 0) r.output.append(buf.data(), n);
  const int status = ::pclose(p);
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

std::string TempPath(const std::string& name) {
  return ::testing::TempDir() + "/noctua_bin_" + std::to_string(::getpid()) + "_" + name;
}

// Every option of CLI11's help ("  --name TYPE=default   description", the description on
// the next, deeper-indented line when the spec is long) must carry a description.
void ExpectEveryFlagDocumented(const std::string& help, const std::vector<std::string>& flags) {
  for (const std::string& f : flags) EXPECT_NE(help.find(f), std::string::npos) << f << "\n" << help;
  std::vector<std::string> lines;
  std::istringstream in(help);
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  const std::regex inline_desc(R"(^\s+-\S.*?\S\s{2,}(\S.*)$)");
  const std::regex option_start(R"(^\s+-)");
  const std::regex continuation(R"(^\s{10,}\S)");
  int options = 0;
  for (size_t i = 0; i < lines.size(); ++i) {
    if (!std::regex_search(lines[i], option_start)) continue;
    ++options;
    std::smatch m;
    const bool inline_ok = std::regex_match(lines[i], m, inline_desc) && m[1].length() > 5;
    const bool next_ok = i + 1 < lines.size() && std::regex_search(lines[i + 1], continuation) &&
                         !std::regex_search(lines[i + 1], option_start);
    EXPECT_TRUE(inline_ok || next_ok) << "undocumented option: " << lines[i];
  }
  EXPECT_GE(options, static_cast<int>(flags.size()));
}

TEST(BinariesTest, HelpDocumentsEveryFlag) {
  const std::vector<std::string> common = {"--log-level", "--config", "--set", "--help"};
  Result r = RunCommand(kBin + "/noctua --help");
  EXPECT_EQ(r.exit_code, 0) << r.output;
  ExpectEveryFlagDocumented(r.output, common);
  EXPECT_NE(r.output.find("demo"), std::string::npos);
  EXPECT_NE(r.output.find("config"), std::string::npos);

  r = RunCommand(kBin + "/noctua demo --help");
  EXPECT_EQ(r.exit_code, 0);
  ExpectEveryFlagDocumented(r.output, {"--pairs", "--matches", "--pixel-noise", "--outliers",
                                       "--seed"});

  std::vector<std::string> server = common;
  for (const char* f : {"--listen", "--port-file", "--max-message-mb", "--shutdown-grace",
                        "--health-listen", "--health-port-file"})
    server.emplace_back(f);
  r = RunCommand(kBin + "/noctua-coordinator --help");
  EXPECT_EQ(r.exit_code, 0);
  std::vector<std::string> coordinator = server;
  coordinator.emplace_back("--state-dir");
  ExpectEveryFlagDocumented(r.output, coordinator);

  r = RunCommand(kBin + "/noctua-localizer --help");
  EXPECT_EQ(r.exit_code, 0);
  std::vector<std::string> localizer = server;
  localizer.emplace_back("--checkpoint");
  ExpectEveryFlagDocumented(r.output, localizer);

  r = RunCommand(kBin + "/noctua-worker --help");
  EXPECT_EQ(r.exit_code, 0);
  std::vector<std::string> worker = common;
  for (const char* f : {"--coordinator", "--device", "--workdir", "--connect-timeout"})
    worker.emplace_back(f);
  ExpectEveryFlagDocumented(r.output, worker);
}

TEST(BinariesTest, BadFlagsAndBadConfigExitNonZeroNamingTheProblem) {
  Result r = RunCommand(kBin + "/noctua demo --no-such-flag");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("--no-such-flag"), std::string::npos) << r.output;

  r = RunCommand(kBin + "/noctua --log-level loud config");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.output.find("--log-level: unknown level 'loud'"), std::string::npos) << r.output;

  const std::string cfg = TempPath("bad.json");
  ASSERT_TRUE(WriteFileAtomic(cfg, R"({"camera": {"calibration": {"fu": "wide"}}})").ok());
  r = RunCommand(kBin + "/noctua --config " + cfg + " config");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.output.find("camera.calibration.fu: expected a number, got a string"),
            std::string::npos)
      << r.output;

  r = RunCommand(kBin + "/noctua --set ransac.sample_size=1 config");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.output.find("ransac.sample_size"), std::string::npos) << r.output;

  r = RunCommand(kBin + "/noctua-coordinator --listen 127.0.0.1:0 --max-message-mb 0");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("--max-message-mb"), std::string::npos) << r.output;
}

TEST(BinariesTest, ConfigCommandPrintsTheEffectiveConfigAsReadableJson) {
  Result r = RunCommand(kBin + "/noctua --log-level warn --set train.epochs=7 config");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  StatusOr<NoctuaConfig> parsed = ParseConfig(r.output, "noctua config output");
  ASSERT_TRUE(parsed.ok()) << parsed.status() << "\n" << r.output;
  EXPECT_EQ(parsed->train.epochs, 7);
  EXPECT_EQ(parsed->camera.calibration.fu, 387.777);

  r = RunCommand(kBin + "/noctua --log-level warn config --describe");
  ASSERT_EQ(r.exit_code, 0);
  EXPECT_NE(r.output.find("ransac.inlier_threshold"), std::string::npos);
  EXPECT_NE(r.output.find("lambda_3, pose loss"), std::string::npos);
}

TEST(BinariesTest, DemoRunsEndToEnd) {
  Result r = RunCommand(kBin + "/noctua demo --pairs 10 --outliers 0.5");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("public (15 it.)"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("noctua"), std::string::npos);
}

// A server process started in the background on port 0.
class ServerProcess {
 public:
  explicit ServerProcess(std::vector<std::string> args) {
    port_file_ = TempPath("port_" + std::to_string(counter_++));
    ::unlink(port_file_.c_str());
    args.push_back("--port-file");
    args.push_back(port_file_);
    args.push_back("--listen");
    args.push_back("127.0.0.1:0");
    pid_ = ::fork();
    if (pid_ == 0) {
      std::vector<char*> argv;
      for (std::string& a : args) argv.push_back(a.data());
      argv.push_back(nullptr);
      ::execv(argv[0], argv.data());
      ::_exit(127);
    }
  }
  ~ServerProcess() {
    if (pid_ > 0) {
      ::kill(pid_, SIGKILL);
      ::waitpid(pid_, nullptr, 0);
    }
  }
  // The bound port, once the port file appears (0 on timeout).
  int WaitForPort() {
    for (int i = 0; i < 300; ++i) {
      std::ifstream in(port_file_);
      int port = 0;
      if (in >> port && port > 0) return port;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    return 0;
  }
  // Sends SIGTERM and returns the exit code (-1 if it did not exit within the timeout).
  int Terminate(double timeout_s) {
    ::kill(pid_, SIGTERM);
    const auto deadline = std::chrono::steady_clock::now() +
                          std::chrono::milliseconds(static_cast<int>(timeout_s * 1000));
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
  static inline int counter_ = 0;
  std::string port_file_;
  pid_t pid_ = -1;
};

grpc::health::v1::HealthCheckResponse::ServingStatus Health(int port,
                                                            const std::string& service = "") {
  auto channel = grpc::CreateChannel("127.0.0.1:" + std::to_string(port),
                                     grpc::InsecureChannelCredentials());
  auto stub = grpc::health::v1::Health::NewStub(channel);
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
  grpc::health::v1::HealthCheckRequest req;
  req.set_service(service);
  grpc::health::v1::HealthCheckResponse resp;
  grpc::Status s = stub->Check(&ctx, req, &resp);
  EXPECT_TRUE(s.ok()) << s.error_message();
  return resp.status();
}

TEST(BinariesTest, CoordinatorServesHealthAndStopsOnSigterm) {
  ServerProcess server({kBin + "/noctua-coordinator", "--log-level", "warn", "--state-dir",
                        TempPath("state")});
  const int port = server.WaitForPort();
  ASSERT_GT(port, 0);
  EXPECT_EQ(Health(port), grpc::health::v1::HealthCheckResponse::SERVING);
  EXPECT_EQ(server.Terminate(15), 0);
}

// Mutual TLS on the main port and --health-listen: the health port answers grpc.health.v1 in
// plaintext (what a kubelet's gRPC probe can speak) and nothing else; the main port still
// refuses a plaintext caller.
TEST(BinariesTest, HealthPortAnswersInPlaintextWhileTheMainPortNeedsACertificate) {
  const std::string dir = TempPath("health_tls");
  std::filesystem::create_directories(dir);
  for (const auto& [name, san] : std::vector<std::pair<std::string, std::string>>{
           {"localhost", " -addext subjectAltName=DNS:localhost,IP:127.0.0.1"}, {"robot", ""}}) {
    const std::string cmd = "openssl req -x509 -newkey rsa:2048 -nodes -keyout " + dir + "/" +
                            name + ".key -out " + dir + "/" + name + ".pem -days 1 -subj /CN=" +
                            name + san + " >/dev/null 2>&1";
    ASSERT_EQ(std::system(cmd.c_str()), 0) << "openssl";
  }
  const std::string health_file = dir + "/health_port";
  ServerProcess server({kBin + "/noctua-coordinator", "--log-level", "warn", "--state-dir",
                        dir + "/state", "--tls-cert", dir + "/localhost.pem", "--tls-key",
                        dir + "/localhost.key", "--tls-client-ca", dir + "/robot.pem",
                        "--health-listen", "127.0.0.1:0", "--health-port-file", health_file});
  const int port = server.WaitForPort();
  ASSERT_GT(port, 0);
  int health_port = 0;
  for (int i = 0; i < 100 && health_port == 0; ++i) {
    std::ifstream in(health_file);
    if (!(in >> health_port)) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  ASSERT_GT(health_port, 0);
  ASSERT_NE(health_port, port);
  EXPECT_EQ(Health(health_port), grpc::health::v1::HealthCheckResponse::SERVING);

  auto plain = [](int p) {
    return grpc::CreateChannel("127.0.0.1:" + std::to_string(p), grpc::InsecureChannelCredentials());
  };
  {  // The jobs service is not on the health port.
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
    v1::ListJobsResponse resp;
    EXPECT_EQ(v1::Jobs::NewStub(plain(health_port))->ListJobs(&ctx, {}, &resp).error_code(),
              grpc::StatusCode::UNIMPLEMENTED);
  }
  {  // The main port does not speak plaintext, not even health.
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(3));
    grpc::health::v1::HealthCheckResponse resp;
    EXPECT_FALSE(grpc::health::v1::Health::NewStub(plain(port))->Check(&ctx, {}, &resp).ok());
  }
  EXPECT_EQ(server.Terminate(15), 0);
  std::filesystem::remove_all(dir);
}

// The health port (--health-listen) mirrors the main port's statuses, the named service's too.
TEST(BinariesTest, LocalizerIsNotServingWithoutAModel) {
  const std::string health_file = TempPath("localizer_health_port");
  ::unlink(health_file.c_str());
  ServerProcess server({kBin + "/noctua-localizer", "--log-level", "warn", "--health-listen",
                        "127.0.0.1:0", "--health-port-file", health_file});
  const int port = server.WaitForPort();
  ASSERT_GT(port, 0);
  EXPECT_EQ(Health(port), grpc::health::v1::HealthCheckResponse::NOT_SERVING);
  int health_port = 0;
  std::ifstream(health_file) >> health_port;
  ASSERT_GT(health_port, 0);
  EXPECT_EQ(Health(health_port), grpc::health::v1::HealthCheckResponse::NOT_SERVING);
  EXPECT_EQ(Health(health_port, "noctua.v1.Localization"),
            grpc::health::v1::HealthCheckResponse::NOT_SERVING);
  EXPECT_EQ(server.Terminate(15), 0);
}

TEST(BinariesTest, WorkerReportsAnUnreachableCoordinator) {
  Result r = RunCommand(kBin + "/noctua-worker --coordinator 127.0.0.1:1 --connect-timeout 0.5");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.output.find("UNAVAILABLE: --coordinator 127.0.0.1:1"), std::string::npos)
      << r.output;
}

}  // namespace
}  // namespace noctua
