// The distributed training service end to end, as processes on loopback: noctua-coordinator,
// 2 or 3 noctua-worker processes training the toy model, and the `noctua job` client.
//
// Every scenario checks the result numerically: from the workers' sample logs, the committed
// updates (each step as executed by the latest round that ran it) must hold every pair of
// every epoch exactly once, and replaying exactly those updates in one process (gradients
// accumulated over the same per-rank micro-batches in the same order, same seed) must give
// the parameters every rank ended with.
#include <signal.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <set>
#include <string>
#include <thread>

#include <gtest/gtest.h>

#include "tests/dist/service_harness.h"

namespace noctua {
namespace {

// float32 parameters after tens of Adam steps: the all-reduce sums in a different order
// than the replay does, so equality holds to rounding, not bit for bit.
constexpr double kReplayTolerance = 2e-5;

struct Job {
  int64_t samples = 610;
  int batch = 20;
  int epochs = 2;
  int64_t seed = 17;
  double lr = 0.01;
  double clip = 1.0;
  int micro = 3;
  int checkpoint_every = 8;
  int min_workers = 2, max_workers = 2;
  double heartbeat_timeout = 10;

  int freeze_first_layer_epochs = 0;

  ToyRegressionOptions model() const {
    ToyRegressionOptions o;
    o.hidden = 32;
    o.freeze_first_layer_epochs = freeze_first_layer_epochs;
    return o;
  }
  TrainSchedule schedule() const { return TrainSchedule{samples, batch, epochs}; }
  v1::JobSpec Spec(const std::string& checkpoint_dir) const {
    v1::JobSpec s;
    s.set_name("service-test");
    s.set_model("toy-regression");
    s.set_model_options("{\"hidden\": 32, \"freeze_first_layer_epochs\": " +
                        std::to_string(freeze_first_layer_epochs) + "}");
    s.set_num_samples(samples);
    s.set_config_json("{\"train\": {\"epochs\": " + std::to_string(epochs) +
                      ", \"batch_size\": " + std::to_string(batch) +
                      ", \"seed\": " + std::to_string(seed) +
                      ", \"learning_rate\": " + std::to_string(lr) +
                      ", \"grad_clip_norm\": " + std::to_string(clip) + "}}");
    s.set_micro_batch_size(micro);
    s.set_min_workers(min_workers);
    s.set_max_workers(max_workers);
    s.set_checkpoint_dir(checkpoint_dir);
    s.set_checkpoint_every_steps(checkpoint_every);
    s.set_heartbeat_timeout_s(heartbeat_timeout);
    s.set_rendezvous_grace_s(0.5);
    s.set_collective_timeout_s(30);
    return s;
  }
};

bool Ended(const v1::JobStatus& s) {
  return s.state() == v1::JOB_SUCCEEDED || s.state() == v1::JOB_FAILED ||
         s.state() == v1::JOB_CANCELLED;
}

// The final round's ranks hold identical parameters, equal to the replay of the committed
// updates. Returns the round -> restore step map for further checks.
std::map<int64_t, int64_t> CheckResult(Cluster& cluster, const Job& job, int final_world) {
  std::map<int64_t, int64_t> restore;
  const auto lineage = CommittedLineage(ReadSampleLogs(cluster.sample_logs()), job.schedule(),
                                        job.checkpoint_every, &restore);
  EXPECT_EQ(static_cast<int64_t>(lineage.size()), job.schedule().total_steps());
  if (lineage.empty()) return restore;
  EXPECT_EQ(lineage.rbegin()->second.world, final_world);
  std::vector<std::vector<at::Tensor>> ranks;
  for (int r = 0; r < final_world; ++r) {
    const std::string path = cluster.final_state_dir() + "/rank-" + std::to_string(r) + ".nck";
    EXPECT_TRUE(std::filesystem::exists(path)) << path;
    ranks.push_back(LoadToyState(path, job.model()));
  }
  for (int r = 1; r < final_world; ++r) {
    EXPECT_EQ(MaxAbsDiff(ranks[0], ranks[r]), 0.0) << "rank " << r << " differs from rank 0";
  }
  auto replay = ReplayLineage(lineage, job.model(), job.lr, job.clip, job.seed);
  const std::vector<at::Tensor> expected = StateOf(*replay);
  const double diff = MaxAbsDiff(ranks[0], expected);
  EXPECT_LT(diff, kReplayTolerance) << "distributed result vs single-process replay";
  // The replay is not trivially close: training moved the parameters far more than that.
  auto untrained = ToyRegressionModel::Create(job.model(), job.lr, job.clip, job.seed, "cpu");
  EXPECT_GT(MaxAbsDiff(StateOf(**untrained), expected), 100 * kReplayTolerance);
  std::printf("replay: max |distributed - single process| = %.3g over %zu steps\n", diff,
              lineage.size());
  return restore;
}

void TrainToCompletion(int workers) {
  Cluster cluster("complete" + std::to_string(workers));
  cluster.StartCoordinator();
  Job job;
  job.min_workers = job.max_workers = workers;
  StatusOr<std::string> id = cluster.Submit(job.Spec(cluster.dir() + "/ck"));
  ASSERT_TRUE(id.ok()) << id.status();
  for (int w = 0; w < workers; ++w) cluster.StartWorker("w" + std::to_string(w), {"--job", *id});
  StatusOr<v1::JobStatus> st = cluster.WaitFor(*id, Ended, 120);
  ASSERT_TRUE(st.ok()) << st.status();
  ASSERT_EQ(st->state(), v1::JOB_SUCCEEDED) << st->message();
  EXPECT_EQ(st->rounds_started(), 1);
  EXPECT_EQ(st->global_step(), job.schedule().total_steps());
  EXPECT_EQ(st->last_checkpoint().global_step(), job.schedule().total_steps());
  for (int w = 0; w < workers; ++w) {
    EXPECT_EQ(cluster.worker("w" + std::to_string(w))->Wait(30), 0) << "worker w" << w;
  }
  CheckResult(cluster, job, workers);
  // Old checkpoints were released: keep_checkpoints (2) remain.
  int files = 0;
  for (const auto& e : std::filesystem::directory_iterator(cluster.dir() + "/ck/" + *id)) {
    files += e.path().extension() == ".nck";
  }
  EXPECT_EQ(files, 2);
}

TEST(ServiceTest, TwoWorkersTrainToCompletionAndMatchASingleProcess) { TrainToCompletion(2); }
TEST(ServiceTest, ThreeWorkersTrainToCompletionAndMatchASingleProcess) { TrainToCompletion(3); }

TEST(ServiceTest, KillNineOfAWorkerMidEpoch) {
  Cluster cluster("killworker");
  cluster.StartCoordinator();
  Job job;
  job.samples = 2000;  // 100 steps per epoch: time to kill mid-epoch
  job.freeze_first_layer_epochs = 1;  // a stage change at the epoch boundary, after the kill
  job.min_workers = 2;
  job.max_workers = 3;
  job.heartbeat_timeout = 3;
  StatusOr<std::string> id = cluster.Submit(job.Spec(cluster.dir() + "/ck"));
  ASSERT_TRUE(id.ok()) << id.status();
  for (int w = 0; w < 3; ++w) cluster.StartWorker("w" + std::to_string(w), {"--job", *id});
  StatusOr<v1::JobStatus> before = cluster.WaitFor(
      *id,
      [](const v1::JobStatus& s) {
        return s.world_size() == 3 && s.global_step() >= 30 && s.last_checkpoint().global_step() >= 8;
      },
      120);
  ASSERT_TRUE(before.ok()) << before.status();
  std::string victim;
  for (const v1::Member& m : before->members()) {
    if (m.rank() == 1) victim = m.name();
  }
  ASSERT_FALSE(victim.empty());
  cluster.worker(victim)->Signal(SIGKILL);
  const int64_t killed_at = before->global_step();
  const int64_t committed_before = before->last_checkpoint().global_step();
  ASSERT_LT(killed_at % 100, 99);  // mid-epoch
  EXPECT_EQ(cluster.worker(victim)->Wait(10), 128 + SIGKILL);

  StatusOr<v1::JobStatus> st = cluster.WaitFor(*id, Ended, 150);
  ASSERT_TRUE(st.ok()) << st.status();
  ASSERT_EQ(st->state(), v1::JOB_SUCCEEDED) << st->message();
  EXPECT_GE(st->rounds_started(), 2);
  for (int w = 0; w < 3; ++w) {
    const std::string name = "w" + std::to_string(w);
    if (name != victim) {
      EXPECT_EQ(cluster.worker(name)->Wait(30), 0) << name;
    }
  }
  const auto restore = CheckResult(cluster, job, 2);
  // The first round after the kill started from a committed checkpoint at or after the one
  // committed before the kill.
  auto after = restore.upper_bound(before->round());
  ASSERT_NE(after, restore.end());
  EXPECT_GE(after->second, committed_before);
  EXPECT_LE(after->second, killed_at + job.checkpoint_every);
}

// Rank 0 killed (SIGKILL, through the worker's NOCTUA_TEST_CRASH hook) at the two moments of
// a checkpoint: after writing step 16 but before committing it, and after the commit was
// acknowledged. The survivor forms a round alone from the last commit (8 in the first case,
// 16 in the second) and the job ends with every step committed once and the parameters of a
// single-process replay of what was committed.
TEST(ServiceTest, KillNineOfRankZeroBetweenSaveAndCommitAndAfterCommit) {
  for (const std::string point : {"saved", "committed"}) {
    SCOPED_TRACE(point);
    Cluster cluster("crash-" + point);
    cluster.StartCoordinator();
    Job job;
    job.min_workers = 1;
    job.max_workers = 2;
    job.heartbeat_timeout = 3;
    StatusOr<std::string> id = cluster.Submit(job.Spec(cluster.dir() + "/ck"));
    ASSERT_TRUE(id.ok()) << id.status();
    // The victim joins first (rank 0 of the first round); the variable reaches its process
    // only (the environment is copied when it starts).
    ::setenv("NOCTUA_TEST_CRASH", (point + ":16").c_str(), 1);
    cluster.StartWorker("victim", {"--job", *id});
    ::unsetenv("NOCTUA_TEST_CRASH");
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    cluster.StartWorker("survivor", {"--job", *id});
    EXPECT_EQ(cluster.worker("victim")->Wait(120), 128 + SIGKILL);
    StatusOr<v1::JobStatus> st = cluster.WaitFor(*id, Ended, 150);
    ASSERT_TRUE(st.ok()) << st.status();
    ASSERT_EQ(st->state(), v1::JOB_SUCCEEDED) << st->message();
    EXPECT_EQ(cluster.worker("survivor")->Wait(30), 0);
    const auto restore = CheckResult(cluster, job, 1);
    // Where the survivor's round after the crash (the last) started: the commit before step
    // 16 when 16 was never committed, step 16 itself when it was.
    ASSERT_FALSE(restore.empty());
    EXPECT_EQ(restore.rbegin()->second, point == "saved" ? 8 : 16);
  }
}

TEST(ServiceTest, KillNineOfTheCoordinatorThenRestartOnTheSameState) {
  Cluster cluster("killcoordinator");
  cluster.StartCoordinator();
  Job job;
  job.samples = 2000;
  StatusOr<std::string> id = cluster.Submit(job.Spec(cluster.dir() + "/ck"));
  ASSERT_TRUE(id.ok()) << id.status();
  for (int w = 0; w < 2; ++w) cluster.StartWorker("w" + std::to_string(w), {"--job", *id});
  StatusOr<v1::JobStatus> before = cluster.WaitFor(
      *id, [](const v1::JobStatus& s) { return s.last_checkpoint().global_step() >= 16; }, 120);
  ASSERT_TRUE(before.ok()) << before.status();
  cluster.coordinator()->Signal(SIGKILL);
  EXPECT_EQ(cluster.coordinator()->Wait(10), 128 + SIGKILL);
  std::this_thread::sleep_for(std::chrono::milliseconds(700));  // workers notice it is gone
  cluster.StartCoordinator(/*reuse_port=*/true);

  StatusOr<v1::JobStatus> st = cluster.WaitFor(*id, Ended, 150);
  ASSERT_TRUE(st.ok()) << st.status();
  ASSERT_EQ(st->state(), v1::JOB_SUCCEEDED) << st->message();
  EXPECT_GE(st->rounds_started(), 2);  // rounds before the crash are in the journal too
  for (int w = 0; w < 2; ++w) EXPECT_EQ(cluster.worker("w" + std::to_string(w))->Wait(30), 0);
  const auto restore = CheckResult(cluster, job, 2);
  auto after = restore.upper_bound(before->round());
  ASSERT_NE(after, restore.end());
  EXPECT_GE(after->second, before->last_checkpoint().global_step());
}

TEST(ServiceTest, SigtermMakesAWorkerLeaveAndTheJobContinues) {
  Cluster cluster("sigterm");
  cluster.StartCoordinator();
  Job job;
  job.samples = 2000;
  job.min_workers = 1;
  job.max_workers = 2;
  StatusOr<std::string> id = cluster.Submit(job.Spec(cluster.dir() + "/ck"));
  ASSERT_TRUE(id.ok()) << id.status();
  for (int w = 0; w < 2; ++w) cluster.StartWorker("w" + std::to_string(w), {"--job", *id});
  StatusOr<v1::JobStatus> before = cluster.WaitFor(
      *id, [](const v1::JobStatus& s) { return s.world_size() == 2 && s.global_step() >= 20; }, 120);
  ASSERT_TRUE(before.ok()) << before.status();
  std::string leaver;
  for (const v1::Member& m : before->members()) {
    if (m.rank() == 1) leaver = m.name();
  }
  const auto t0 = std::chrono::steady_clock::now();
  cluster.worker(leaver)->Signal(SIGTERM);
  EXPECT_EQ(cluster.worker(leaver)->Wait(15), 0);  // finished its step, left, exited cleanly
  EXPECT_LT(std::chrono::steady_clock::now() - t0, std::chrono::seconds(10));
  StatusOr<v1::JobStatus> st = cluster.WaitFor(*id, Ended, 150);
  ASSERT_TRUE(st.ok()) << st.status();
  ASSERT_EQ(st->state(), v1::JOB_SUCCEEDED) << st->message();
  for (int w = 0; w < 2; ++w) {
    const std::string name = "w" + std::to_string(w);
    if (name != leaver) {
      EXPECT_EQ(cluster.worker(name)->Wait(30), 0);
    }
  }
  CheckResult(cluster, job, 1);
}

// The newest committed checkpoint is damaged on storage while no worker runs (`damage` gets
// its path and size): the workers of the next round find its crc32 wrong, the coordinator sets
// it aside (the job's status says so) and they restore the commit before it; the job then
// trains to the same parameters as a single process replaying what was committed.
void DamageTheNewestCheckpointAndResume(
    const std::string& name, const std::function<void(const std::string&, int64_t)>& damage) {
  Cluster cluster(name);
  cluster.StartCoordinator();
  Job job;
  job.samples = 2000;
  job.heartbeat_timeout = 3;  // the killed round ends soon
  StatusOr<std::string> id = cluster.Submit(job.Spec(cluster.dir() + "/ck"));
  ASSERT_TRUE(id.ok()) << id.status();
  for (int w = 0; w < 2; ++w) cluster.StartWorker("w" + std::to_string(w), {"--job", *id});
  ASSERT_TRUE(cluster
                  .WaitFor(*id, [](const v1::JobStatus& s) {
                    return s.last_checkpoint().global_step() >= 16;
                  }, 120)
                  .ok());
  // Frozen, the workers commit nothing more: the status names the newest commit for good.
  for (int w = 0; w < 2; ++w) cluster.worker("w" + std::to_string(w))->Signal(SIGSTOP);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  StatusOr<v1::JobStatus> frozen = cluster.Get(*id);
  ASSERT_TRUE(frozen.ok()) << frozen.status();
  const v1::CheckpointRef bad = frozen->last_checkpoint();
  for (int w = 0; w < 2; ++w) {
    cluster.worker("w" + std::to_string(w))->Signal(SIGKILL);
    EXPECT_EQ(cluster.worker("w" + std::to_string(w))->Wait(10), 128 + SIGKILL);
  }
  damage(bad.path(), bad.size_bytes());
  for (int w = 2; w < 4; ++w) cluster.StartWorker("w" + std::to_string(w), {"--job", *id});

  StatusOr<v1::JobStatus> st = cluster.WaitFor(*id, Ended, 150);
  ASSERT_TRUE(st.ok()) << st.status();
  ASSERT_EQ(st->state(), v1::JOB_SUCCEEDED) << st->message();
  ASSERT_EQ(st->rejected_checkpoints_size(), 1);
  EXPECT_EQ(st->rejected_checkpoints(0).checkpoint().global_step(), bad.global_step());
  EXPECT_NE(st->rejected_checkpoints(0).reason().find("crc32"), std::string::npos)
      << st->rejected_checkpoints(0).reason();
  for (int w = 2; w < 4; ++w) EXPECT_EQ(cluster.worker("w" + std::to_string(w))->Wait(30), 0);
  std::string out;
  EXPECT_EQ(cluster.RunClient("job --coordinator " + cluster.address() + " --token-file " +
                                  cluster.token_file() + " status " + *id,
                              &out), 0);
  EXPECT_NE(out.find("set aside       step " + std::to_string(bad.global_step())),
            std::string::npos) << out;
  const auto restore = CheckResult(cluster, job, 2);
  // The first round that trained after the damage started from the commit before it.
  auto after = restore.upper_bound(frozen->round());
  ASSERT_NE(after, restore.end());
  EXPECT_EQ(after->second, bad.global_step() - job.checkpoint_every);
}

TEST(ServiceTest, AFlippedByteInTheNewestCheckpointSetsItAsideAndTrainingResumesBefore) {
  DamageTheNewestCheckpointAndResume("badcheckpoint", [](const std::string& path, int64_t size) {
    std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
    ASSERT_TRUE(f.good()) << path;
    f.seekg(size / 2);
    char c = 0;
    f.read(&c, 1);
    c = static_cast<char>(c ^ 0x10);
    f.seekp(size / 2);
    f.write(&c, 1);
  });
}

// Cut to half its size, as a full disk or a torn copy leaves it.
TEST(ServiceTest, ATruncatedNewestCheckpointIsSetAsideAndTrainingResumesBefore) {
  DamageTheNewestCheckpointAndResume("cutcheckpoint", [](const std::string& path, int64_t size) {
    std::error_code ec;
    std::filesystem::resize_file(path, static_cast<uintmax_t>(size / 2), ec);
    ASSERT_FALSE(ec) << path << ": " << ec.message();
  });
}

}  // namespace
}  // namespace noctua
