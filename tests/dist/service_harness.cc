#include "tests/dist/service_harness.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <set>
#include <thread>

#include <ATen/ATen.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <torch/csrc/autograd/grad_mode.h>

#include "core/util/files.h"
#include "proto/convert/status_convert.h"
#include "rpc/token.h"

namespace noctua {

// ---- Process ------------------------------------------------------------------------------

Process::Process(const std::vector<std::string>& argv, const std::string& log_path) {
  std::vector<std::string> args = argv;
  std::vector<char*> cargs;
  for (std::string& a : args) cargs.push_back(a.data());
  cargs.push_back(nullptr);
  const pid_t parent = ::getpid();
  pid_ = ::fork();
  if (pid_ == 0) {
    // Only async-signal-safe calls until exec: the test process has threads.
    ::prctl(PR_SET_PDEATHSIG, SIGKILL);
    if (::getppid() != parent) ::_exit(126);
    const int fd = ::open(log_path.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
    if (fd >= 0) {
      ::dup2(fd, 1);
      ::dup2(fd, 2);
    }
    // The test blocks no signals, but make sure the child starts with none blocked.
    sigset_t none;
    sigemptyset(&none);
    ::sigprocmask(SIG_SETMASK, &none, nullptr);
    ::execv(cargs[0], cargs.data());
    ::_exit(127);
  }
}

Process::~Process() {
  if (Running()) {
    ::kill(pid_, SIGKILL);
    Wait(30);
  }
}

void Process::Signal(int sig) {
  if (pid_ > 0) ::kill(pid_, sig);
}

bool Process::Running() {
  if (pid_ <= 0 || status_ != -1) return false;
  int st = 0;
  const pid_t r = ::waitpid(pid_, &st, WNOHANG);
  if (r == pid_) {
    status_ = WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
    return false;
  }
  return true;
}

int Process::Wait(double timeout_s) {
  const auto deadline = std::chrono::steady_clock::now() +
                        std::chrono::milliseconds(static_cast<int64_t>(timeout_s * 1000));
  while (Running()) {
    if (std::chrono::steady_clock::now() > deadline) return -1;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return status_;
}

// ---- Sample logs and the committed lineage ------------------------------------------------

std::vector<MicroBatchLog> ReadSampleLogs(const std::vector<std::string>& paths) {
  std::vector<MicroBatchLog> out;
  for (const std::string& path : paths) {
    std::ifstream in(path);
    std::string line;
    while (std::getline(in, line)) {
      nlohmann::json j = nlohmann::json::parse(line, nullptr, /*allow_exceptions=*/false);
      if (j.is_discarded()) continue;  // torn by kill -9
      MicroBatchLog m;
      m.round = j["round"];
      m.rank = j["rank"];
      m.world = j["world"];
      m.epoch = j["epoch"];
      m.step = j["step"];
      m.global_step = j["global_step"];
      m.micro = j["micro"];
      m.count = j["count"];
      m.ids = j["ids"].get<std::vector<int64_t>>();
      out.push_back(std::move(m));
    }
  }
  return out;
}

std::map<int64_t, CommittedStep> CommittedLineage(const std::vector<MicroBatchLog>& logs,
                                                 const TrainSchedule& schedule,
                                                 int64_t checkpoint_every,
                                                 std::map<int64_t, int64_t>* round_restore) {
  // round -> global step -> execution
  std::map<int64_t, std::map<int64_t, CommittedStep>> runs;
  for (const MicroBatchLog& m : logs) {
    CommittedStep& s = runs[m.round][m.global_step];
    s.round = m.round;
    s.epoch = m.epoch;
    s.step = m.step;
    s.count = m.count;
    s.world = m.world;
    if (s.micro.size() < static_cast<size_t>(m.world)) s.micro.resize(static_cast<size_t>(m.world));
    auto& parts = s.micro[static_cast<size_t>(m.rank)];
    if (parts.size() <= static_cast<size_t>(m.micro)) parts.resize(static_cast<size_t>(m.micro) + 1);
    parts[static_cast<size_t>(m.micro)] = m.ids;
  }
  round_restore->clear();
  for (const auto& [round, steps] : runs) (*round_restore)[round] = steps.begin()->first - 1;

  std::map<int64_t, CommittedStep> lineage;
  for (int64_t g = 1; g <= schedule.total_steps(); ++g) {
    const CommittedStep* chosen = nullptr;
    for (auto it = runs.rbegin(); it != runs.rend(); ++it) {
      auto s = it->second.find(g);
      if (s != it->second.end()) {
        chosen = &s->second;
        break;
      }
    }
    if (!chosen) {
      ADD_FAILURE() << "no round logged global step " << g;
      continue;
    }
    lineage[g] = *chosen;
  }
  // Rounds after the first start right after a checkpoint.
  const int64_t spe = schedule.steps_per_epoch();
  for (const auto& [round, restore] : *round_restore) {
    if (round == round_restore->begin()->first) continue;
    EXPECT_TRUE(restore == 0 || restore % spe == 0 ||
                (checkpoint_every > 0 && restore % checkpoint_every == 0))
        << "round " << round << " starts after step " << restore << ", not a checkpoint";
  }
  // Every counted step is complete; every pair of every epoch is counted exactly once.
  std::map<int64_t, std::vector<int>> seen;
  for (const auto& [g, s] : lineage) {
    EXPECT_EQ(s.epoch, (g - 1) / spe) << g;
    EXPECT_EQ(s.count, schedule.StepCount((g - 1) % spe)) << g;
    int64_t n = 0;
    for (int r = 0; r < s.world; ++r) {
      const auto [b, e] = RankSlice(s.count, s.world, r);
      const auto& parts = r < static_cast<int>(s.micro.size()) ? s.micro[static_cast<size_t>(r)]
                                                               : std::vector<std::vector<int64_t>>();
      int64_t got = 0;
      for (const auto& p : parts) got += static_cast<int64_t>(p.size());
      EXPECT_EQ(got, e - b) << "step " << g << " round " << s.round << " rank " << r;
      n += got;
      auto& epoch_seen = seen[s.epoch];
      epoch_seen.resize(static_cast<size_t>(schedule.num_samples), 0);
      for (const auto& p : parts) {
        for (int64_t id : p) epoch_seen[static_cast<size_t>(id)]++;
      }
    }
    EXPECT_EQ(n, s.count) << g;
  }
  EXPECT_EQ(static_cast<int64_t>(seen.size()), schedule.epochs);
  for (const auto& [epoch, counts] : seen) {
    for (size_t id = 0; id < counts.size(); ++id) {
      EXPECT_EQ(counts[id], 1) << "epoch " << epoch << " pair " << id;
    }
  }
  return lineage;
}

std::vector<at::Tensor> StateOf(ToyRegressionModel& model) {
  std::vector<at::Tensor> out;
  for (const at::Tensor& p : model.parameters()) out.push_back(p.detach().clone());
  for (const at::Tensor& b : model.buffers()) out.push_back(b.detach().clone());
  return out;
}

std::unique_ptr<ToyRegressionModel> ReplayLineage(const std::map<int64_t, CommittedStep>& lineage,
                                                  const ToyRegressionOptions& options,
                                                  double learning_rate, double grad_clip_norm,
                                                  int64_t seed) {
  auto model = ToyRegressionModel::Create(options, learning_rate, grad_clip_norm, seed, "cpu");
  EXPECT_TRUE(model.ok());
  ToyRegressionModel& m = **model;
  int64_t epoch = -1;
  for (const auto& [g, s] : lineage) {
    if (s.epoch != epoch) {
      epoch = s.epoch;
      EXPECT_TRUE(m.BeginEpoch(epoch).ok());
    }
    m.ZeroGrad();
    const at::Tensor start = m.buffers()[0].detach().clone();
    // Ranks 1.. first, each from rank 0's buffer; rank 0 last, so its buffer carries on.
    for (int r = static_cast<int>(s.micro.size()) - 1; r >= 0; --r) {
      {
        at::NoGradGuard ng;
        m.buffers()[0].copy_(start);
      }
      for (const auto& ids : s.micro[static_cast<size_t>(r)]) {
        EXPECT_TRUE(m.ForwardBackward(ids, static_cast<double>(ids.size()) / s.count).ok());
      }
    }
    EXPECT_TRUE(m.OptimizerStep().ok());
  }
  return std::move(*model);
}

std::vector<at::Tensor> LoadToyState(const std::string& path, const ToyRegressionOptions& options) {
  auto model = ToyRegressionModel::Create(options, 0.01, 0, 0, "cpu");
  int64_t e = 0, s = 0;
  const Status st = (*model)->Load(path, &e, &s);
  EXPECT_TRUE(st.ok()) << st;
  return st.ok() ? StateOf(**model) : std::vector<at::Tensor>();
}

double MaxAbsDiff(const std::vector<at::Tensor>& a, const std::vector<at::Tensor>& b) {
  if (a.size() != b.size()) return 1e30;
  double d = 0;
  for (size_t i = 0; i < a.size(); ++i) d = std::max(d, (a[i] - b[i]).abs().max().item<double>());
  return d;
}

// ---- Cluster ------------------------------------------------------------------------------

namespace {
const std::string kBin = NOCTUA_BIN_DIR;
}

Cluster::Cluster(const std::string& name) {
  dir_ = ::testing::TempDir() + "/noctua_dist_" + std::to_string(::getpid()) + "_" + name;
  std::filesystem::remove_all(dir_);
  std::filesystem::create_directories(dir_ + "/ck");
  token_ = *GenerateToken();
  worker_token_ = *GenerateToken();
  EXPECT_TRUE(WriteFileAtomic(token_file(), token_ + "\n").ok());
  EXPECT_TRUE(WriteFileAtomic(worker_token_file(), worker_token_ + "\n").ok());
}

Cluster::~Cluster() {
  workers_.clear();
  coordinator_.reset();
  // Tokens are never logged: check every log this cluster wrote.
  for (const auto& entry : std::filesystem::directory_iterator(dir_)) {
    if (entry.path().extension() != ".log") continue;
    StatusOr<std::string> text = ReadFileToString(entry.path().string());
    if (text.ok()) {
      EXPECT_EQ(text->find(token_), std::string::npos) << "token in " << entry.path();
      EXPECT_EQ(text->find(worker_token_), std::string::npos) << "token in " << entry.path();
    }
  }
  // Kept on failure, or when NOCTUA_KEEP_TEST_DIRS is set, for the logs.
  if (!::testing::Test::HasFailure() && !std::getenv("NOCTUA_KEEP_TEST_DIRS")) {
    std::filesystem::remove_all(dir_);
  }
}

void Cluster::StartCoordinator(bool reuse_port) {
  const std::string port_file = dir_ + "/port." + std::to_string(++coordinator_starts_);
  const std::string listen = "127.0.0.1:" + std::to_string(reuse_port ? port_ : 0);
  coordinator_ = std::make_unique<Process>(
      std::vector<std::string>{kBin + "/noctua-coordinator", "--listen", listen, "--port-file",
                               port_file, "--state-dir", dir_ + "/state", "--token-file",
                               token_file(), "--worker-token-file", worker_token_file(),
                               "--verify-checkpoints", "crc32", "--log-level", "info"},
      coordinator_log());
  for (int i = 0; i < 600; ++i) {
    std::ifstream in(port_file);
    int p = 0;
    if (in >> p && p > 0) {
      port_ = p;
      return;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ADD_FAILURE() << "the coordinator did not start; see " << coordinator_log();
}

Process* Cluster::StartWorker(const std::string& name, const std::vector<std::string>& extra) {
  std::vector<std::string> args = {kBin + "/noctua-worker", "--coordinator", address(),
                                   "--token-file", worker_token_file(), "--name", name,
                                   "--sample-log", dir_ + "/samples-" + name + ".jsonl",
                                   "--final-state-dir", final_state_dir(), "--threads", "1",
                                   "--bucket-mb", "0.001", "--coordinator-timeout", "60",
                                   "--log-level",
                                   std::getenv("NOCTUA_TEST_WORKER_LOG") ? std::getenv("NOCTUA_TEST_WORKER_LOG") : "info"};
  args.insert(args.end(), extra.begin(), extra.end());
  workers_[name] = std::make_unique<Process>(args, dir_ + "/worker-" + name + ".log");
  return workers_[name].get();
}

std::vector<std::string> Cluster::sample_logs() const {
  std::vector<std::string> out;
  for (const auto& [name, p] : workers_) out.push_back(dir_ + "/samples-" + name + ".jsonl");
  return out;
}

std::unique_ptr<v1::Jobs::Stub> Cluster::Stub() {
  return v1::Jobs::NewStub(grpc::CreateChannel(address(), grpc::InsecureChannelCredentials()));
}

StatusOr<std::string> Cluster::Submit(const v1::JobSpec& spec) {
  grpc::ClientContext ctx;
  AddToken(&ctx, token_);
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  v1::SubmitJobRequest req;
  *req.mutable_spec() = spec;
  v1::SubmitJobResponse resp;
  NOCTUA_RETURN_IF_ERROR(FromGrpcStatus(Stub()->SubmitJob(&ctx, req, &resp)));
  return resp.job_id();
}

StatusOr<v1::JobStatus> Cluster::Get(const std::string& job_id) {
  grpc::ClientContext ctx;
  AddToken(&ctx, token_);
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
  v1::GetJobRequest req;
  req.set_job_id(job_id);
  v1::JobStatus st;
  NOCTUA_RETURN_IF_ERROR(FromGrpcStatus(Stub()->GetJob(&ctx, req, &st)));
  return st;
}

StatusOr<v1::JobStatus> Cluster::WaitFor(const std::string& job_id,
                                         const std::function<bool(const v1::JobStatus&)>& done,
                                         double timeout_s) {
  const auto deadline = std::chrono::steady_clock::now() +
                        std::chrono::milliseconds(static_cast<int64_t>(timeout_s * 1000));
  StatusOr<v1::JobStatus> last = UnavailableError("never answered");
  while (std::chrono::steady_clock::now() < deadline) {
    StatusOr<v1::JobStatus> st = Get(job_id);
    if (st.ok()) {
      last = st;
      if (done(*st)) return st;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return last.ok() ? StatusOr<v1::JobStatus>(DeadlineExceededError(
                         "timed out; last state " + v1::JobState_Name(last->state()) + " at step " +
                         std::to_string(last->global_step())))
                   : last;
}

int Cluster::RunClient(const std::string& args, std::string* output) {
  const std::string cmd = kBin + "/noctua " + args + " 2>&1";
  FILE* p = ::popen(cmd.c_str(), "r");
  if (!p) return -1;
  std::array<char, 4096> buf{};
  size_t n;
  output->clear();
  while ((n = std::fread(buf.data(), 1, buf.size(), p)) > 0) output->append(buf.data(), n);
  const int status = ::pclose(p);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

}  // namespace noctua
