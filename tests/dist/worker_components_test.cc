// The worker's parts, in-process: the toy model's contract (loss_scale, checkpoints), bucketed
// gradient all-reduce over a real Gloo group (with and without overlap) against a
// single-process computation, and Gloo bootstrapping from the coordinator's store over RPC.
#include <unistd.h>

#include <filesystem>
#include <future>
#include <thread>

#include <ATen/ATen.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <torch/csrc/autograd/grad_mode.h>
#include <torch/csrc/distributed/c10d/HashStore.hpp>

#include "core/util/files.h"
#include "server/coordinator/coordinator.h"
#include "worker/coordinator_client.h"
#include "worker/grad_reducer.h"
#include "worker/model_registry.h"
#include "worker/process_group.h"
#include "worker/rpc_store.h"
#include "worker/toy_regression.h"

namespace noctua {
namespace {

using Ms = std::chrono::milliseconds;

std::string TestDir() {
  const std::string d = ::testing::TempDir() + "/noctua_worker_" + std::to_string(::getpid()) + "_" +
                        ::testing::UnitTest::GetInstance()->current_test_info()->name();
  std::filesystem::remove_all(d);
  std::filesystem::create_directories(d);
  return d;
}

std::unique_ptr<ToyRegressionModel> Toy(int64_t seed, double momentum = 0.1, int hidden = 16) {
  ToyRegressionOptions o;
  o.hidden = hidden;
  o.momentum = momentum;
  auto m = ToyRegressionModel::Create(o, 0.01, 0.0, seed, "cpu");
  EXPECT_TRUE(m.ok()) << m.status();
  return std::move(*m);
}

std::vector<at::Tensor> Grads(DataParallelModel& m) {
  std::vector<at::Tensor> out;
  for (const at::Tensor& p : m.parameters()) out.push_back(p.grad().defined() ? p.grad().clone() : at::zeros_like(p));
  return out;
}

double MaxDiff(const std::vector<at::Tensor>& a, const std::vector<at::Tensor>& b) {
  double d = 0;
  for (size_t i = 0; i < a.size(); ++i) d = std::max(d, (a[i] - b[i]).abs().max().item<double>());
  return d;
}

std::vector<int64_t> Range(int64_t a, int64_t b) {
  std::vector<int64_t> v;
  for (int64_t i = a; i < b; ++i) v.push_back(i);
  return v;
}

// A job's stages (spec.num_stages) reach the factory; one that cannot train them refuses the
// job before reading any data, naming the field: a one-stage method asked for two, a
// two-stage method whose options also name one stage's start, the toy model.
TEST(ModelRegistryTest, StagesAModelCannotRunAreRefusedNamingTheField) {
  const ModelRegistry registry = DefaultModelRegistry();
  const NoctuaConfig config;
  struct Case {
    const char* model;
    const char* options;
    const char* field;
  };
  for (const Case& c : {Case{"featnet", "", "spec.num_stages: featnet has 1 stage (got 2)"},
                        Case{"transnet-after-featnet", "{\"stage\": 1}", "spec.model_options"},
                        Case{"transnet-after-featnet", "{\"pretrained_featnet\": \"/f\"}",
                             "spec.model_options"},
                        Case{"toy-regression", "", "spec.num_stages: toy-regression"}}) {
    SCOPED_TRACE(std::string(c.model) + " " + c.options);
    ModelContext ctx;
    ctx.model = c.model;
    ctx.model_options = c.options;
    ctx.config = &config;
    ctx.data_path = "/nonexistent";
    ctx.num_stages = 2;
    StatusOr<std::unique_ptr<DataParallelModel>> m = registry.Create(ctx);
    ASSERT_FALSE(m.ok());
    EXPECT_EQ(m.status().code(), StatusCode::kInvalidArgument) << m.status();
    EXPECT_NE(m.status().message().find(c.field), std::string::npos) << m.status();
  }
}

TEST(ToyRegressionTest, DataIsDeterministicPerSample) {
  ToyRegressionOptions o;
  at::Tensor x1, y1, x2, y2;
  ToyRegressionData(o, {5, 9}, &x1, &y1);
  ToyRegressionData(o, {9}, &x2, &y2);
  EXPECT_TRUE(at::equal(x1[1], x2[0]));
  EXPECT_TRUE(at::equal(y1[1], y2[0]));
  EXPECT_FALSE(at::equal(x1[0], x1[1]));
  // Inputs are roughly N(offset, 1): check the mean of feature 2 (offset 1.0) over many ids.
  at::Tensor x, y;
  ToyRegressionData(o, Range(0, 4000), &x, &y);
  EXPECT_NEAR(x.select(1, 2).mean().item<double>(), 1.0, 0.06);
  EXPECT_NEAR(x.select(1, 0).std().item<double>(), 1.0, 0.06);
}

TEST(ToyRegressionTest, LossScaleGivesTheGradientOfTheGlobalMean) {
  // Two micro-batches weighted by their share == one pass over their union (momentum 0, so
  // the input mean buffer does not change in between).
  auto split = Toy(3, /*momentum=*/0.0);
  auto whole = Toy(3, 0.0);
  split->ZeroGrad();
  whole->ZeroGrad();
  ASSERT_TRUE(split->ForwardBackward(Range(0, 3), 3.0 / 10).ok());
  ASSERT_TRUE(split->ForwardBackward(Range(3, 10), 7.0 / 10).ok());
  auto losses = whole->ForwardBackward(Range(0, 10), 1.0);
  ASSERT_TRUE(losses.ok());
  EXPECT_LT(MaxDiff(Grads(*split), Grads(*whole)), 1e-6);
  // Finite differences on a few weights of the first layer: d(mse)/dw.
  at::Tensor w = whole->parameters()[0];
  const at::Tensor g = w.grad().clone();
  for (int64_t k : {0, 7, 33}) {
    const double eps = 1e-2;
    double plus, minus;
    {
      at::NoGradGuard ng;
      w.view({-1})[k] += eps;
    }
    whole->ZeroGrad();
    plus = whole->ForwardBackward(Range(0, 10), 1.0)->at("mse");
    {
      at::NoGradGuard ng;
      w.view({-1})[k] -= 2 * eps;
    }
    whole->ZeroGrad();
    minus = whole->ForwardBackward(Range(0, 10), 1.0)->at("mse");
    {
      at::NoGradGuard ng;
      w.view({-1})[k] += eps;
    }
    EXPECT_NEAR((plus - minus) / (2 * eps), g.view({-1})[k].item<double>(), 2e-3) << k;
  }
}

TEST(ToyRegressionTest, CheckpointRoundTripContinuesBitIdentically) {
  const std::string dir = TestDir();
  auto a = Toy(11);
  for (int s = 0; s < 3; ++s) {
    a->ZeroGrad();
    ASSERT_TRUE(a->ForwardBackward(Range(s * 4, s * 4 + 4), 1.0).ok());
    ASSERT_TRUE(a->OptimizerStep().ok());
  }
  ASSERT_TRUE(a->Save(dir + "/c.nck", 1, 3).ok());
  auto b = Toy(99);  // different initialisation: everything must come from the file
  int64_t epoch = 0, step = 0;
  ASSERT_TRUE(b->Load(dir + "/c.nck", &epoch, &step).ok());
  EXPECT_EQ(epoch, 1);
  EXPECT_EQ(step, 3);
  for (int s = 3; s < 6; ++s) {
    for (auto* m : {a.get(), b.get()}) {
      m->ZeroGrad();
      ASSERT_TRUE(m->ForwardBackward(Range(s * 4, s * 4 + 4), 1.0).ok());
      ASSERT_TRUE(m->OptimizerStep().ok());
    }
  }
  for (size_t i = 0; i < a->parameters().size(); ++i) {
    EXPECT_TRUE(at::equal(a->parameters()[i], b->parameters()[i])) << i;
  }
  EXPECT_TRUE(at::equal(a->buffers()[0], b->buffers()[0]));
}

// Two ranks in threads over a Gloo group bootstrapped from an in-memory c10d store.
void ReducerAgreesWithSingleProcess(bool overlap) {
  auto store = c10::make_intrusive<c10d::HashStore>();
  std::vector<std::unique_ptr<ToyRegressionModel>> models;
  models.push_back(Toy(5));
  models.push_back(Toy(5));
  // Rank 0: two micro-batches of 3; rank 1: one of 4; 10 pairs in the step.
  const std::vector<std::vector<std::vector<int64_t>>> micro = {{Range(0, 3), Range(3, 6)},
                                                                {Range(6, 10)}};
  std::vector<std::vector<at::Tensor>> reduced(2);
  std::vector<int> in_backward(2), buckets(2);
  auto rank_main = [&](int rank) {
    CommGroupOptions o;
    o.timeout = Ms(30000);
    auto group = CreateCommGroup(store, rank, 2, o);
    ASSERT_TRUE(group.ok()) << group.status();
    GradReducer reducer(models[rank]->parameters(), group->get(), /*bucket_bytes=*/256, overlap);
    models[rank]->ZeroGrad();
    for (size_t k = 0; k < micro[rank].size(); ++k) {
      if (k + 1 == micro[rank].size()) reducer.ArmFinalBackward();
      ASSERT_TRUE(models[rank]->ForwardBackward(micro[rank][k], micro[rank][k].size() / 10.0).ok());
    }
    ASSERT_TRUE(reducer.Finish({}, Ms(30000)).ok());
    reduced[rank] = Grads(*models[rank]);
    in_backward[rank] = reducer.launched_in_backward();
    buckets[rank] = reducer.num_buckets();
  };
  std::thread t0(rank_main, 0), t1(rank_main, 1);
  t0.join();
  t1.join();
  // The same sums, accumulated in one process; rank 1's micro-batch sees the input mean it
  // had on rank 1 (the initial one).
  auto ref = Toy(5);
  ref->ZeroGrad();
  const at::Tensor initial_mean = ref->buffers()[0].clone();
  ASSERT_TRUE(ref->ForwardBackward(Range(0, 3), 0.3).ok());
  ASSERT_TRUE(ref->ForwardBackward(Range(3, 6), 0.3).ok());
  {
    at::NoGradGuard ng;
    ref->buffers()[0].copy_(initial_mean);
  }
  ASSERT_TRUE(ref->ForwardBackward(Range(6, 10), 0.4).ok());
  const std::vector<at::Tensor> expected = Grads(*ref);
  EXPECT_GT(buckets[0], 3);
  EXPECT_LT(MaxDiff(reduced[0], expected), 1e-6);
  EXPECT_LT(MaxDiff(reduced[1], expected), 1e-6);
  EXPECT_EQ(MaxDiff(reduced[0], reduced[1]), 0.0);  // every rank holds the same sum
  if (overlap) {
    EXPECT_GT(in_backward[0], 0) << "no bucket started during backward";
    EXPECT_GT(in_backward[1], 0);
  } else {
    EXPECT_EQ(in_backward[0], 0);
  }
}

TEST(GradReducerTest, OverlappedBucketsAgreeWithASingleProcessSum) { ReducerAgreesWithSingleProcess(true); }
TEST(GradReducerTest, BucketsAfterBackwardAgreeWithASingleProcessSum) { ReducerAgreesWithSingleProcess(false); }

TEST(GradReducerTest, BroadcastCopiesRankZerosTensors) {
  auto store = c10::make_intrusive<c10d::HashStore>();
  std::vector<std::unique_ptr<ToyRegressionModel>> models;
  models.push_back(Toy(1));
  models.push_back(Toy(2));
  ASSERT_FALSE(at::equal(models[0]->parameters()[0], models[1]->parameters()[0]));
  auto rank_main = [&](int rank) {
    auto group = CreateCommGroup(store, rank, 2, CommGroupOptions());
    ASSERT_TRUE(group.ok());
    std::vector<at::Tensor> all = models[rank]->parameters();
    for (const at::Tensor& b : models[rank]->buffers()) all.push_back(b);
    ASSERT_TRUE(BroadcastFromRank0(all, group->get(), {}, Ms(30000)).ok());
  };
  {
    at::NoGradGuard ng;
    models[0]->buffers()[0].fill_(0.25);
  }
  std::thread t0(rank_main, 0), t1(rank_main, 1);
  t0.join();
  t1.join();
  for (size_t i = 0; i < models[0]->parameters().size(); ++i) {
    EXPECT_TRUE(at::equal(models[0]->parameters()[i], models[1]->parameters()[i]));
  }
  EXPECT_TRUE(at::equal(models[1]->buffers()[0], at::full({8}, 0.25)));
}

// The coordinator in-process, served on a loopback port.
class RpcStoreTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = TestDir();
    CoordinatorOptions o;
    o.store.state_dir = dir_ + "/state";
    o.token = "t0ken";
    coordinator_ = std::move(*Coordinator::Create(o));
    coordinator_->Start();
    grpc::ServerBuilder b;
    b.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port_);
    for (grpc::Service* s : coordinator_->services()) b.RegisterService(s);
    server_ = b.BuildAndStart();
    client_ = std::make_unique<CoordinatorClient>(
        grpc::CreateChannel("127.0.0.1:" + std::to_string(port_), grpc::InsecureChannelCredentials()),
        "t0ken", 5.0);
  }
  void TearDown() override {
    coordinator_->Stop();
    server_->Shutdown(std::chrono::system_clock::now());
  }
  std::string SubmitJob(int workers) {
    v1::JobSpec s;
    s.set_model("toy-regression");
    s.set_num_samples(16);
    s.set_config_json(R"({"train": {"epochs": 1, "batch_size": 4}})");
    s.set_min_workers(workers);
    s.set_checkpoint_dir(dir_ + "/ck");
    return coordinator_->store()->Submit(s)->job_id();
  }
  v1::JoinResponse Join(const std::string& job, const std::string& id) {
    v1::JoinRequest r;
    r.set_job_id(job);
    r.set_worker_id(id);
    r.set_wait_ms(5000);
    for (int i = 0; i < 10; ++i) {
      auto resp = client_->Join(r, {});
      EXPECT_TRUE(resp.ok()) << resp.status();
      if (resp.ok()) r.set_member_key(resp->member_key());  // the id is ours from now on
      if (!resp.ok() || resp->outcome() != v1::JoinResponse::WAIT) return resp.ok() ? *resp : v1::JoinResponse();
    }
    return v1::JoinResponse();
  }
  static v1::WorkerScope ScopeOf(const v1::JoinResponse& j) {
    v1::WorkerScope s;
    s.set_job_id(j.job_id());
    s.set_worker_id(j.worker_id());
    s.set_member_key(j.member_key());
    s.set_round(j.round());
    return s;
  }

  std::string dir_;
  std::unique_ptr<Coordinator> coordinator_;
  std::unique_ptr<grpc::Server> server_;
  int port_ = 0;
  std::unique_ptr<CoordinatorClient> client_;
};

TEST_F(RpcStoreTest, GlooBootstrapsFromTheCoordinatorAndReduces) {
  const std::string job = SubmitJob(2);
  auto a = std::async(std::launch::async, [&] { return Join(job, "wa"); });
  auto b = std::async(std::launch::async, [&] { return Join(job, "wb"); });
  const v1::JoinResponse ja = a.get(), jb = b.get();
  ASSERT_EQ(ja.outcome(), v1::JoinResponse::ASSIGNED);
  ASSERT_EQ(jb.outcome(), v1::JoinResponse::ASSIGNED);
  std::vector<at::Tensor> results(2);
  std::vector<int64_t> added(2);
  auto rank_main = [&](const v1::JoinResponse& j) {
    auto store = c10::make_intrusive<RpcStore>(client_.get(), ScopeOf(j), Ms(20000), nullptr);
    auto group = CreateCommGroup(store, j.rank(), j.world_size(), CommGroupOptions());
    ASSERT_TRUE(group.ok()) << group.status();
    at::Tensor t = at::arange(5, at::kFloat) * (j.rank() + 1);
    ASSERT_TRUE(WaitForWork((*group)->AllReduceSum(t), {}, Ms(20000)).ok());
    results[j.rank()] = t;
    added[j.rank()] = store->add("counter", 1);  // the store's other calls, as c10d uses them
    EXPECT_TRUE(store->check({"counter"}));
    EXPECT_FALSE(store->check({"no-such-key"}));
  };
  std::thread t0([&] { rank_main(ja); });
  std::thread t1([&] { rank_main(jb); });
  t0.join();
  t1.join();
  for (int r = 0; r < 2; ++r) EXPECT_TRUE(at::equal(results[r], at::arange(5, at::kFloat) * 3)) << r;
  EXPECT_EQ(added[0] + added[1], 3);  // 1 and 2, in either order
}

TEST_F(RpcStoreTest, GroupSetUpStopsPromptlyWhenTheRoundEnds) {
  const std::string job = SubmitJob(2);
  auto a = std::async(std::launch::async, [&] { return Join(job, "wa"); });
  auto b = std::async(std::launch::async, [&] { return Join(job, "wb"); });
  const v1::JoinResponse ja = a.get();
  b.get();
  ASSERT_EQ(ja.outcome(), v1::JoinResponse::ASSIGNED);
  // Only one rank sets up; its peer never comes. Cancelling the job ends the round.
  auto store = c10::make_intrusive<RpcStore>(client_.get(), ScopeOf(ja), Ms(60000), nullptr);
  auto setup = std::async(std::launch::async, [&] {
    return CreateCommGroup(store, ja.rank(), 2, CommGroupOptions()).status();
  });
  std::this_thread::sleep_for(Ms(500));
  const auto t0 = std::chrono::steady_clock::now();
  ASSERT_TRUE(coordinator_->store()->Cancel(job, "test").ok());
  const Status s = setup.get();
  EXPECT_FALSE(s.ok()) << "set-up succeeded without its peer";
  EXPECT_LT(std::chrono::steady_clock::now() - t0, Ms(5000));
}

TEST_F(RpcStoreTest, StoreCallsWithoutTheTokenFail) {
  const std::string job = SubmitJob(1);
  const v1::JoinResponse j = Join(job, "wa");
  CoordinatorClient no_token(
      grpc::CreateChannel("127.0.0.1:" + std::to_string(port_), grpc::InsecureChannelCredentials()), "",
      1.0);
  RpcStore store(&no_token, ScopeOf(j), Ms(2000), nullptr);
  try {
    store.set("k", {1, 2});
    FAIL() << "set without a token succeeded";
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("UNAUTHENTICATED"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace noctua
