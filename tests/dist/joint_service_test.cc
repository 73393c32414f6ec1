// The real model through the distributed service: two noctua-worker processes train the
// joint TransNet + FeatNet model (method "joint") on a tiny rendered dataset. Both ranks must
// end with identical parameters, equal to a single-process replay that computes each rank's
// gradient from the same micro-batches (loss scaled by its share of the global batch), sums
// them in rank order and takes the same Adam step. The replay uses PairTrainingModel
// directly, so the check covers what the service adds: sharding, data reading by sample id,
// all-reduce, broadcast and checkpoints.
#include <cmath>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <memory>

#include <ATen/ATen.h>
#include <ATen/Parallel.h>
#include <gtest/gtest.h>
#include <torch/utils.h>

#include "core/inference/checkpoint.h"
#include "core/train/local_trainer.h"
#include "core/train/pair_training_model.h"
#include "core/util/json_fields.h"
#include "tests/dist/service_harness.h"
#include "tests/support/tiny_dataset.h"

namespace noctua {
namespace {

constexpr int64_t kSamples = 8, kBatch = 4, kSeed = 23;

NoctuaConfig JobConfig() {
  NoctuaConfig c = testing::GetTinyDataset().config;
  c.train.epochs = 1;
  c.train.batch_size = kBatch;
  c.train.seed = kSeed;
  c.train.learning_rate = 1e-3;
  c.train.outlier_tolerance = 1000.0;  // tiny images: few keypoints; keep every pair usable
  c.train.min_inliers = 3;
  c.train.keypoint_only_epochs = 0;
  return c;
}

std::unique_ptr<DataParallelModel> MakeModel(const NoctuaConfig& config,
                                             Method method = Method::kJoint) {
  PairTrainingModelOptions o;
  o.data_dir = testing::GetTinyDataset().root;
  o.manifest = testing::GetTinyDataset().manifest;
  o.seed = kSeed;
  StatusOr<std::unique_ptr<PairTrainingModel>> m =
      CreatePairTrainingModel(method, config, o);
  EXPECT_TRUE(m.ok()) << m.status();
  return m.ok() ? std::move(m).value() : nullptr;
}

std::vector<at::Tensor> Params(DataParallelModel& m) {
  std::vector<at::Tensor> out;
  for (const at::Tensor& p : m.parameters()) out.push_back(p.detach().clone());
  return out;
}

double MaxDiff(const std::vector<at::Tensor>& a, const std::vector<at::Tensor>& b) {
  EXPECT_EQ(a.size(), b.size());
  double d = 0;
  for (size_t i = 0; i < a.size() && i < b.size(); ++i) {
    d = std::max(d, (a[i] - b[i]).abs().max().item<double>());
  }
  return d;
}

// A job of `model` on the tiny dataset: `config` and `samples` as given, between `min_w` and
// `max_w` workers, committing every `checkpoint_every` steps (0: at epoch ends) under `dir`.
v1::JobSpec TinyJobSpec(const std::string& name, const std::string& model,
                        const NoctuaConfig& config, int64_t samples, int micro_batch, int min_w,
                        int max_w, const std::string& dir, int checkpoint_every) {
  const testing::TinyDataset& data = testing::GetTinyDataset();
  v1::JobSpec spec;
  spec.set_name(name);
  spec.set_model(model);
  spec.set_model_options("{\"manifest\": \"" + data.manifest + "\"}");
  spec.set_data_path(data.root);
  spec.set_num_samples(samples);
  spec.set_config_json(WriteJsonFields(config));
  spec.set_micro_batch_size(micro_batch);
  spec.set_min_workers(min_w);
  spec.set_max_workers(max_w);
  spec.set_checkpoint_dir(dir);
  spec.set_checkpoint_every_steps(checkpoint_every);
  spec.set_rendezvous_grace_s(0.5);
  spec.set_collective_timeout_s(120);
  return spec;
}

bool Ended(const v1::JobStatus& s) {
  return s.state() == v1::JOB_SUCCEEDED || s.state() == v1::JOB_FAILED ||
         s.state() == v1::JOB_CANCELLED;
}

// FeatNet's parameters as saved at `path`.
std::vector<at::Tensor> FeatNetParamsAt(const NoctuaConfig& config, const std::string& path) {
  std::unique_ptr<DataParallelModel> m = MakeModel(config, Method::kFeatNet);
  int64_t epoch = 0, step = 0;
  Status s = m ? m->Load(path, &epoch, &step) : InternalError("no model");
  EXPECT_TRUE(s.ok()) << s;
  return m ? Params(*m) : std::vector<at::Tensor>{};
}

// |got - expected| over |expected - start|, all parameters together: how far apart two runs
// ended, as a share of how far training moved. Also returns |expected - start|.
double RelativeUpdateDifference(const std::vector<at::Tensor>& got,
                                const std::vector<at::Tensor>& expected,
                                const std::vector<at::Tensor>& start, double* update_norm) {
  EXPECT_EQ(got.size(), expected.size());
  double moved2 = 0, diff2 = 0;
  for (size_t i = 0; i < expected.size() && i < got.size(); ++i) {
    moved2 += (expected[i] - start[i]).to(at::kDouble).pow(2).sum().item<double>();
    diff2 += (got[i] - expected[i]).to(at::kDouble).pow(2).sum().item<double>();
  }
  *update_norm = std::sqrt(moved2);
  return std::sqrt(diff2 / moved2);
}

TEST(JointServiceTest, TwoWorkersTrainTheJointModelAndMatchASingleProcess) {
  at::set_num_threads(1);  // the workers run with --threads 1: same kernels, same sums
  const NoctuaConfig config = JobConfig();

  Cluster cluster("joint2");
  cluster.StartCoordinator();
  const v1::JobSpec spec = TinyJobSpec("joint-service-test", "joint", config, kSamples, 1, 2, 2,
                                       cluster.dir() + "/ck", 1);
  StatusOr<std::string> id = cluster.Submit(spec);
  ASSERT_TRUE(id.ok()) << id.status();
  cluster.StartWorker("w0", {"--job", *id});
  cluster.StartWorker("w1", {"--job", *id});
  StatusOr<v1::JobStatus> st = cluster.WaitFor(*id, Ended, 400);
  ASSERT_TRUE(st.ok()) << st.status();
  ASSERT_EQ(st->state(), v1::JOB_SUCCEEDED) << st->message();
  const TrainSchedule schedule{kSamples, kBatch, 1};
  ASSERT_EQ(st->global_step(), schedule.total_steps());
  EXPECT_EQ(cluster.worker("w0")->Wait(60), 0);
  EXPECT_EQ(cluster.worker("w1")->Wait(60), 0);

  // Every rank's final parameters.
  std::vector<std::vector<at::Tensor>> ranks;
  for (int r = 0; r < 2; ++r) {
    std::unique_ptr<DataParallelModel> m = MakeModel(config);
    ASSERT_NE(m, nullptr);
    int64_t epoch = 0, step = 0;
    const std::string path = cluster.final_state_dir() + "/rank-" + std::to_string(r) + ".nck";
    Status s = m->Load(path, &epoch, &step);
    ASSERT_TRUE(s.ok()) << s;
    ranks.push_back(Params(*m));
  }
  EXPECT_EQ(MaxDiff(ranks[0], ranks[1]), 0.0) << "the ranks' parameters differ";

  // The replay: each step's gradient = sum over ranks of that rank's accumulated micro-batch
  // gradients, in rank order (what a 2-rank all-reduce sums).
  std::map<int64_t, int64_t> restore;
  const auto lineage = CommittedLineage(ReadSampleLogs(cluster.sample_logs()), schedule,
                                        /*checkpoint_every=*/1, &restore);
  ASSERT_EQ(static_cast<int64_t>(lineage.size()), schedule.total_steps());
  std::unique_ptr<DataParallelModel> replay = MakeModel(config);
  ASSERT_NE(replay, nullptr);
  const std::vector<at::Tensor> initial = Params(*replay);
  ASSERT_TRUE(replay->BeginEpoch(0).ok());
  std::vector<at::Tensor> params = replay->parameters();
  for (const auto& [global_step, step] : lineage) {
    ASSERT_EQ(step.world, 2);
    std::vector<at::Tensor> sum;
    for (const auto& rank_micro : step.micro) {
      replay->ZeroGrad();
      for (const std::vector<int64_t>& ids : rank_micro) {
        auto l = replay->ForwardBackward(
            ids, static_cast<double>(ids.size()) / static_cast<double>(step.count));
        ASSERT_TRUE(l.ok()) << l.status();
      }
      for (size_t i = 0; i < params.size(); ++i) {
        at::Tensor g = params[i].grad().defined() ? params[i].grad().clone()
                                                  : at::zeros_like(params[i]);
        if (sum.size() <= i) {
          sum.push_back(g);
        } else {
          sum[i] = sum[i] + g;
        }
      }
    }
    {
      torch::NoGradGuard no_grad;
      for (size_t i = 0; i < params.size(); ++i) {
        if (!params[i].grad().defined()) params[i].mutable_grad() = at::zeros_like(params[i]);
        params[i].mutable_grad().copy_(sum[i]);
      }
    }
    ASSERT_TRUE(replay->OptimizerStep().ok());
  }
  const std::vector<at::Tensor> expected = Params(*replay);
  const double diff = MaxDiff(ranks[0], expected);
  const double moved = MaxDiff(initial, expected);
  std::printf("joint replay: max |distributed - single process| = %.3g, training moved %.3g\n",
              diff, moved);
  EXPECT_LT(diff, 1e-5);
  EXPECT_GT(moved, 1e-4);  // two Adam steps at lr 1e-3 moved the parameters
}

// Issue 18's one loop: `noctua train --local` and a cluster job are the same loop, so from the
// same seed a one-worker job ends with exactly the parameters of the local run, bit for bit,
// and a two-worker job with the same global batch ends with them up to the order of float
// sums (each rank's half-batch gradient is summed by the all-reduce, where one process sums
// the whole batch inside backward). The local run is also interrupted halfway and resumed:
// it continues the same trajectory.
TEST(OneLoopTest, TrainLocalAndOneAndTwoWorkerJobsTakeTheSameSteps) {
  at::set_num_threads(1);  // the workers run with --threads 1: same kernels, same sums
  const testing::TinyDataset& data = testing::GetTinyDataset();
  NoctuaConfig config = JobConfig();
  config.train.batch_size = 8;
  // train --local trains the whole train split (no validation pairs held out).
  const int64_t samples = testing::TinyDatasetOptions{}.train_pairs;
  const TrainSchedule schedule{samples, config.train.batch_size, config.train.epochs};
  ASSERT_GE(schedule.total_steps(), 3);

  const std::string dir = ::testing::TempDir() + "/noctua-one-loop";
  std::filesystem::remove_all(dir);
  LocalTrainOptions lo;
  lo.data_dir = data.root;
  lo.manifest = data.manifest;
  lo.validation_pairs = 0;
  lo.out_dir = dir + "/local";
  StatusOr<std::string> local = TrainLocal(Method::kFeatNet, config, lo, {});
  ASSERT_TRUE(local.ok()) << local.status();
  // The same run stopped after one step and resumed from its latest checkpoint.
  lo.out_dir = dir + "/resumed";
  lo.max_steps = 1;
  ASSERT_TRUE(TrainLocal(Method::kFeatNet, config, lo, {}).ok());
  lo.max_steps = 0;
  lo.resume = "auto";
  StatusOr<std::string> resumed = TrainLocal(Method::kFeatNet, config, lo, {});
  ASSERT_TRUE(resumed.ok()) << resumed.status();

  auto params_of = [&](const std::string& path) { return FeatNetParamsAt(config, path); };
  auto run_job = [&](int workers) {
    Cluster cluster("one-loop-" + std::to_string(workers));
    cluster.StartCoordinator();
    StatusOr<std::string> id = cluster.Submit(TinyJobSpec(
        "one-loop", "featnet", config, samples, 0, workers, workers, cluster.dir() + "/ck", 0));
    EXPECT_TRUE(id.ok()) << id.status();
    if (!id.ok()) return std::vector<at::Tensor>{};
    for (int w = 0; w < workers; ++w) cluster.StartWorker("w" + std::to_string(w), {"--job", *id});
    StatusOr<v1::JobStatus> st = cluster.WaitFor(*id, Ended, 400);
    EXPECT_TRUE(st.ok() && st->state() == v1::JOB_SUCCEEDED)
        << (st.ok() ? st->message() : st.status().ToString());
    for (int w = 0; w < workers; ++w) {
      EXPECT_EQ(cluster.worker("w" + std::to_string(w))->Wait(60), 0);
    }
    return params_of(cluster.final_state_dir() + "/rank-0.nck");
  };

  const std::vector<at::Tensor> expected = params_of(*local);
  ASSERT_FALSE(expected.empty());
  const std::vector<at::Tensor> after_resume = params_of(*resumed);
  const std::vector<at::Tensor> one = run_job(1);
  const std::vector<at::Tensor> two = run_job(2);
  ASSERT_EQ(one.size(), expected.size());
  ASSERT_EQ(two.size(), expected.size());
  ASSERT_EQ(after_resume.size(), expected.size());
  for (size_t i = 0; i < expected.size(); ++i) {
    EXPECT_TRUE(at::equal(one[i], expected[i])) << "parameter " << i << " of the one-worker job";
    EXPECT_TRUE(at::equal(after_resume[i], expected[i])) << "parameter " << i << " after resume";
  }
  std::unique_ptr<DataParallelModel> initial = MakeModel(config, Method::kFeatNet);
  ASSERT_NE(initial, nullptr);
  const std::vector<at::Tensor> start = Params(*initial);
  // Adam turns a gradient of rounding-noise size into a step of the full learning rate (its
  // update is m / sqrt(v)), so a parameter whose gradient is ~0 can move by lr where the
  // other run's does not: the largest difference is no measure. The update as a whole is.
  // Measured (2026-12-21): 2.7 % of the update's norm, the largest element 0.003 (3 steps of
  // lr 1e-3), 24 % of the elements off by more than 1e-5. The gradients themselves agree to
  // 7e-8 of their norm (PairTrainingModelTest), and the same two-worker run against a replay
  // of its own micro-batches to 1e-5 (JointServiceTest): what differs is the float order of
  // half-batch sums against one whole-batch sum, amplified by Adam. Before the losses were
  // averaged over every pair of the batch, the gradients differed by 57 %.
  double moved2 = 0, diff2 = 0;
  int64_t elements = 0, far = 0;
  for (size_t i = 0; i < expected.size(); ++i) {
    const at::Tensor update = (expected[i] - start[i]).to(at::kDouble);
    const at::Tensor d = (two[i] - expected[i]).to(at::kDouble);
    moved2 += update.pow(2).sum().item<double>();
    diff2 += d.pow(2).sum().item<double>();
    elements += d.numel();
    far += (d.abs() > 1e-5).sum().item<int64_t>();
  }
  const double relative = std::sqrt(diff2 / moved2);
  const double share_far = static_cast<double>(far) / static_cast<double>(elements);
  std::printf("one loop: |update| %.3g; two workers - local: %.3g of it, %.3g of the elements "
              "differ by more than 1e-5 (largest %.3g)\n",
              std::sqrt(moved2), relative, share_far, MaxDiff(two, expected));
  EXPECT_GT(std::sqrt(moved2), 1e-3);
  EXPECT_LT(relative, 0.1);
}

// Resume at another world size: a FeatNet job trained by one worker until its first committed
// checkpoint, that worker stopped (SIGTERM: it leaves after its step), then continued by two
// workers from that checkpoint, ends where `train --local` of the same seed ends, up to the
// float order of the two-worker steps (as above). Were the remaining steps re-sharded onto
// other samples, or the optimiser's state lost, the update would differ by a large part of
// itself, not by a few percent.
TEST(OneLoopTest, AJobResumedAtAnotherWorldSizeContinuesTheSameTrajectory) {
  at::set_num_threads(1);
  const testing::TinyDataset& data = testing::GetTinyDataset();
  NoctuaConfig config = JobConfig();
  config.train.batch_size = 8;
  config.train.epochs = 3;  // enough steps that the first worker stops well before the end
  const int64_t samples = testing::TinyDatasetOptions{}.train_pairs;
  const TrainSchedule schedule{samples, config.train.batch_size, config.train.epochs};
  ASSERT_GE(schedule.total_steps(), 6);

  const std::string dir = ::testing::TempDir() + "/noctua-resized";
  std::filesystem::remove_all(dir);
  LocalTrainOptions lo;
  lo.data_dir = data.root;
  lo.manifest = data.manifest;
  lo.validation_pairs = 0;
  lo.out_dir = dir + "/local";
  StatusOr<std::string> local = TrainLocal(Method::kFeatNet, config, lo, {});
  ASSERT_TRUE(local.ok()) << local.status();

  Cluster cluster("resized");
  cluster.StartCoordinator();
  StatusOr<std::string> id = cluster.Submit(
      TinyJobSpec("resized", "featnet", config, samples, 0, 1, 2, cluster.dir() + "/ck", 1));
  ASSERT_TRUE(id.ok()) << id.status();
  cluster.StartWorker("first", {"--job", *id});
  StatusOr<v1::JobStatus> st = cluster.WaitFor(
      *id, [](const v1::JobStatus& s) { return !s.last_checkpoint().path().empty(); }, 300);
  ASSERT_TRUE(st.ok() && !st->last_checkpoint().path().empty());
  cluster.worker("first")->Signal(SIGTERM);
  EXPECT_EQ(cluster.worker("first")->Wait(120), 0);
  st = cluster.Get(*id);
  ASSERT_TRUE(st.ok()) << st.status();
  const int64_t stopped_at = st->global_step();
  ASSERT_LT(stopped_at, schedule.total_steps()) << "the first worker trained the whole job";

  for (const char* w : {"second", "third"}) cluster.StartWorker(w, {"--job", *id});
  st = cluster.WaitFor(*id, Ended, 400);
  ASSERT_TRUE(st.ok() && st->state() == v1::JOB_SUCCEEDED)
      << (st.ok() ? st->message() : st.status().ToString());
  EXPECT_GE(st->round(), 2);
  for (const char* w : {"second", "third"}) EXPECT_EQ(cluster.worker(w)->Wait(60), 0);
  // Both later workers trained, in a round of two (their sample logs: worker.cc).
  for (const char* w : {"second", "third"}) {
    std::ifstream in(cluster.dir() + "/samples-" + w + ".jsonl");
    const std::string log((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    EXPECT_NE(log.find("\"world\":2,"), std::string::npos) << w << " trained in no round of two";
  }

  auto params_of = [&](const std::string& path) { return FeatNetParamsAt(config, path); };
  const std::vector<at::Tensor> expected = params_of(*local);
  const std::vector<at::Tensor> resized = params_of(cluster.final_state_dir() + "/rank-0.nck");
  std::unique_ptr<DataParallelModel> initial = MakeModel(config, Method::kFeatNet);
  ASSERT_NE(initial, nullptr);
  const std::vector<at::Tensor> start = Params(*initial);
  ASSERT_EQ(resized.size(), expected.size());
  double update = 0;
  const double relative = RelativeUpdateDifference(resized, expected, start, &update);
  std::printf("resized job: stopped at step %lld of %lld, |update| %.3g, resized - local: %.3g "
              "of it\n",
              static_cast<long long>(stopped_at), static_cast<long long>(schedule.total_steps()),
              update, relative);
  EXPECT_GT(update, 1e-3);
  EXPECT_LT(relative, 0.1);
}

// The networks of transnet-after-featnet as its stage-1 model reads them from the checkpoint
// at `path`, or as initialised (`path` empty).
struct BothNetworks {
  std::vector<at::Tensor> featnet, transnet;
};
BothNetworks BothNetworksAt(const NoctuaConfig& config, const std::string& path) {
  PairTrainingModelOptions o;
  o.data_dir = testing::GetTinyDataset().root;
  o.manifest = testing::GetTinyDataset().manifest;
  o.seed = kSeed;
  o.stage = path.empty() ? 0 : 1;
  o.init_checkpoint = path;
  StatusOr<std::unique_ptr<PairTrainingModel>> m =
      CreatePairTrainingModel(Method::kTransNetAfterFeatNet, config, o);
  EXPECT_TRUE(m.ok()) << m.status();
  BothNetworks out;
  if (!m.ok()) return out;
  const ModelBundle& b = (*m)->bundle();
  for (const at::Tensor& p : b.featnet->parameters()) out.featnet.push_back(p.detach().clone());
  for (const at::Tensor& p : b.transnet->parameters()) out.transnet.push_back(p.detach().clone());
  return out;
}

bool AllEqual(const std::vector<at::Tensor>& a, const std::vector<at::Tensor>& b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i) {
    if (!at::equal(a[i], b[i])) return false;
  }
  return true;
}

// Issue 18: a two-stage method as one cluster job. transnet-after-featnet's job trains FeatNet
// alone (stage 1), then TransNet in front of that FeatNet with a fresh optimiser (stage 2), in
// a round of its own that restores stage 1's last checkpoint; a one-worker job ends with the
// networks of `noctua train --local` from the same seed, bit for bit. keypoint_only_epochs = 1
// with one-epoch stages: each stage's first epoch is keypoint-only, as in the local loop; a
// job that counted the warm-up from its own first epoch would switch the pose loss on in
// stage 2 and end elsewhere.
TEST(OneLoopTest, ATwoStageMethodAsOneJobTakesTheStepsOfTrainLocal) {
  at::set_num_threads(1);
  const testing::TinyDataset& data = testing::GetTinyDataset();
  NoctuaConfig config = JobConfig();
  config.train.batch_size = 8;
  config.train.keypoint_only_epochs = 1;
  const int64_t samples = testing::TinyDatasetOptions{}.train_pairs;
  const TrainSchedule stage{samples, config.train.batch_size, config.train.epochs};

  const std::string dir = ::testing::TempDir() + "/noctua-two-stage";
  std::filesystem::remove_all(dir);
  LocalTrainOptions lo;
  lo.data_dir = data.root;
  lo.manifest = data.manifest;
  lo.validation_pairs = 0;
  lo.out_dir = dir + "/local";
  StatusOr<std::string> local = TrainLocal(Method::kTransNetAfterFeatNet, config, lo, {});
  ASSERT_TRUE(local.ok()) << local.status();

  Cluster cluster("two-stage");
  cluster.StartCoordinator();
  v1::JobSpec spec = TinyJobSpec("two-stage", "transnet-after-featnet", config, samples, 0, 1, 1,
                                 cluster.dir() + "/ck", 0);
  spec.set_num_stages(2);
  StatusOr<std::string> id = cluster.Submit(spec);
  ASSERT_TRUE(id.ok()) << id.status();
  cluster.StartWorker("w0", {"--job", *id});
  StatusOr<v1::JobStatus> st = cluster.WaitFor(*id, Ended, 400);
  ASSERT_TRUE(st.ok() && st->state() == v1::JOB_SUCCEEDED)
      << (st.ok() ? st->message() : st.status().ToString());
  EXPECT_EQ(cluster.worker("w0")->Wait(60), 0);
  EXPECT_EQ(st->total_steps(), 2 * stage.total_steps());
  EXPECT_EQ(st->stage(), 1);
  EXPECT_EQ(st->rounds_started(), 2);  // one round a stage

  const BothNetworks expected = BothNetworksAt(config, *local);
  const BothNetworks job = BothNetworksAt(config, cluster.final_state_dir() + "/rank-0.nck");
  ASSERT_FALSE(expected.featnet.empty());
  ASSERT_FALSE(expected.transnet.empty());
  EXPECT_TRUE(AllEqual(job.featnet, expected.featnet)) << "FeatNet (stage 1)";
  EXPECT_TRUE(AllEqual(job.transnet, expected.transnet)) << "TransNet (stage 2)";
  // Both stages trained: each network moved from its initialisation.
  const BothNetworks start = BothNetworksAt(config, "");
  EXPECT_FALSE(AllEqual(expected.featnet, start.featnet));
  EXPECT_FALSE(AllEqual(expected.transnet, start.transnet));
}

}  // namespace
}  // namespace noctua
