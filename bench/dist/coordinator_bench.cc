// The coordinator's cost per training step, in-process over loopback gRPC:
//   - ReportProgress (rank 0, every step), as an RPC and as the JobStore call alone;
//   - Heartbeat (every worker, every heartbeat_timeout / 5 s);
//   - GetAssignment of a 20,000-pair epoch (every rank, once per epoch);
//   - CommitCheckpoint (journal append + fsync; every checkpoint).
// Run: build-*/bench/dist_coordinator_bench [--benchmark_filter=...]
#include <unistd.h>

#include <filesystem>

#include <benchmark/benchmark.h>
#include <spdlog/spdlog.h>
#include <grpcpp/grpcpp.h>

#include "core/util/files.h"
#include "noctua/v1/workers.grpc.pb.h"
#include "server/coordinator/coordinator.h"
#include "rpc/file_crc.h"
#include "rpc/token.h"

namespace noctua {
namespace {

constexpr const char* kToken = "bench-token";

// A coordinator with one running job of `world` members, served on loopback.
class Fixture {
 public:
  explicit Fixture(int world, int64_t samples = 20000, int batch = 32) {
    dir_ = "/tmp/noctua_coord_bench_" + std::to_string(::getpid());
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_ + "/ck");
    CoordinatorOptions o;
    o.store.state_dir = dir_ + "/state";
    o.token = kToken;
    coordinator_ = std::move(*Coordinator::Create(o));
    coordinator_->Start();
    grpc::ServerBuilder b;
    b.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port_);
    for (grpc::Service* s : coordinator_->services()) b.RegisterService(s);
    server_ = b.BuildAndStart();
    stub_ = v1::Workers::NewStub(
        grpc::CreateChannel("127.0.0.1:" + std::to_string(port_), grpc::InsecureChannelCredentials()));
    v1::JobSpec spec;
    spec.set_model("toy-regression");
    spec.set_num_samples(samples);
    spec.set_config_json("{\"train\": {\"epochs\": 100000, \"batch_size\": " + std::to_string(batch) + "}}");
    spec.set_min_workers(world);
    spec.set_checkpoint_dir(dir_ + "/ck");
    spec.set_heartbeat_timeout_s(600);
    job_ = coordinator_->store()->Submit(spec)->job_id();
    std::vector<std::thread> joins;
    scopes_.resize(static_cast<size_t>(world));
    for (int w = 0; w < world; ++w) {
      joins.emplace_back([this, w] {
        v1::JoinRequest r;
        r.set_job_id(job_);
        r.set_worker_id("w" + std::to_string(w));
        r.set_wait_ms(5000);
        auto resp = coordinator_->store()->Join(r, std::chrono::milliseconds(5000), {});
        scopes_[static_cast<size_t>(resp->rank())].set_job_id(job_);
        scopes_[static_cast<size_t>(resp->rank())].set_worker_id(resp->worker_id());
        scopes_[static_cast<size_t>(resp->rank())].set_member_key(resp->member_key());
        scopes_[static_cast<size_t>(resp->rank())].set_round(resp->round());
      });
    }
    for (auto& t : joins) t.join();
  }
  ~Fixture() {
    coordinator_->Stop();
    server_->Shutdown(std::chrono::system_clock::now());
    std::filesystem::remove_all(dir_);
  }
  const v1::WorkerScope& scope(int rank) const { return scopes_[static_cast<size_t>(rank)]; }
  v1::Workers::Stub* stub() { return stub_.get(); }
  JobStore* store() { return coordinator_->store(); }
  const std::string& dir() const { return dir_; }
  const std::string& job() const { return job_; }

 private:
  std::string dir_, job_;
  std::unique_ptr<Coordinator> coordinator_;
  std::unique_ptr<grpc::Server> server_;
  int port_ = 0;
  std::unique_ptr<v1::Workers::Stub> stub_;
  std::vector<v1::WorkerScope> scopes_;
};

v1::ProgressReport Report(const v1::WorkerScope& scope, int64_t step) {
  v1::ProgressReport p;
  *p.mutable_scope() = scope;
  p.set_global_step(step);
  p.set_step_in_epoch(step % 625);
  p.set_epoch(step / 625);
  p.set_pairs(32);
  (*p.mutable_losses())["mse"] = 0.5;
  (*p.mutable_losses())["mae"] = 0.25;
  return p;
}

void BM_ReportProgressRpc(benchmark::State& state) {
  Fixture f(2);
  int64_t step = 0;
  for (auto _ : state) {
    grpc::ClientContext ctx;
    AddToken(&ctx, kToken);
    v1::ProgressAck ack;
    if (!f.stub()->ReportProgress(&ctx, Report(f.scope(0), ++step), &ack).ok()) state.SkipWithError("rpc");
  }
}
BENCHMARK(BM_ReportProgressRpc)->UseRealTime();

void BM_ReportProgressStore(benchmark::State& state) {
  Fixture f(2);
  int64_t step = 0;
  for (auto _ : state) benchmark::DoNotOptimize(f.store()->ReportProgress(Report(f.scope(0), ++step)));
}
BENCHMARK(BM_ReportProgressStore);

void BM_HeartbeatRpc(benchmark::State& state) {
  Fixture f(2);
  v1::HeartbeatRequest req;
  *req.mutable_scope() = f.scope(1);
  for (auto _ : state) {
    grpc::ClientContext ctx;
    AddToken(&ctx, kToken);
    v1::HeartbeatResponse resp;
    if (!f.stub()->Heartbeat(&ctx, req, &resp).ok()) state.SkipWithError("rpc");
  }
}
BENCHMARK(BM_HeartbeatRpc)->UseRealTime();

// One rank's shard of a 20,000-pair epoch (a new epoch each time: the permutation is built).
void BM_GetAssignmentRpc20k(benchmark::State& state) {
  const int world = static_cast<int>(state.range(0));
  Fixture f(world);
  int64_t epoch = 0;
  for (auto _ : state) {
    grpc::ClientContext ctx;
    AddToken(&ctx, kToken);
    v1::GetAssignmentRequest req;
    *req.mutable_scope() = f.scope(0);
    req.set_epoch(epoch++);
    v1::Assignment a;
    if (!f.stub()->GetAssignment(&ctx, req, &a).ok()) state.SkipWithError("rpc");
  }
  state.counters["steps_per_epoch"] = 625;
}
BENCHMARK(BM_GetAssignmentRpc20k)->Arg(2)->Arg(8)->UseRealTime()->Unit(benchmark::kMillisecond);

void BM_CommitCheckpointRpc(benchmark::State& state) {
  Fixture f(1, 1 << 30, 1);
  const std::string dir = f.dir() + "/ck/" + f.job();
  std::filesystem::create_directories(dir);
  int64_t step = 0;
  for (auto _ : state) {
    ++step;
    const std::string path = dir + "/step-" + std::to_string(step);
    state.PauseTiming();
    (void)WriteFileAtomic(path, std::string(4096, 'x'));
    state.ResumeTiming();
    grpc::ClientContext ctx;
    AddToken(&ctx, kToken);
    v1::CommitCheckpointRequest req;
    *req.mutable_scope() = f.scope(0);
    v1::CheckpointRef* c = req.mutable_checkpoint();
    c->set_path(path);
    c->set_size_bytes(4096);
    c->set_crc32(*FileCrc32(path));
    c->set_epoch(step / (1 << 30));
    c->set_step_in_epoch(step % (1 << 30));
    c->set_global_step(step);
    v1::CommitCheckpointResponse resp;
    const grpc::Status s = f.stub()->CommitCheckpoint(&ctx, req, &resp);
    if (!s.ok()) state.SkipWithError(s.error_message().c_str());
    for (const std::string& p : resp.release_paths()) ::unlink(p.c_str());
  }
}
BENCHMARK(BM_CommitCheckpointRpc)->UseRealTime()->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace noctua

int main(int argc, char** argv) {
  spdlog::set_level(spdlog::level::warn);  // the store logs every event at info
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  return 0;
}
