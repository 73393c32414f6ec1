// The JobStore's state machine, driven directly with a fake clock: validation, rendezvous
// between min and max workers, heartbeat deadlines, stale rounds, shards, commits, scale-up,
// restart from the journal.
#include "server/coordinator/job_store.h"

#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <map>
#include <set>
#include <thread>

#include <google/protobuf/unknown_field_set.h>
#include <gtest/gtest.h>

#include "core/util/files.h"
#include "rpc/file_crc.h"

namespace noctua {
namespace {

using std::chrono::milliseconds;

class JobStoreTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = ::testing::TempDir() + "/noctua_jobstore_" + std::to_string(::getpid()) + "_" +
           ::testing::UnitTest::GetInstance()->current_test_info()->name();
    std::filesystem::remove_all(dir_);
    ASSERT_TRUE(MakeDirectories(dir_ + "/ck").ok());
    Reopen();
  }
  void Reopen() {
    store_.reset();
    JobStoreOptions o;
    o.state_dir = dir_ + "/state";
    o.roots = roots_;
    o.compact_after_records = compact_after_;
    o.clock = [this] { return now_; };
    auto s = JobStore::Open(o);
    ASSERT_TRUE(s.ok()) << s.status();
    store_ = std::move(*s);
  }
  void Advance(double seconds) {
    now_ += std::chrono::duration_cast<std::chrono::steady_clock::duration>(
        std::chrono::duration<double>(seconds));
  }
  v1::JobSpec Spec(int min_w, int max_w, int64_t samples = 40, int batch = 8, int epochs = 2) {
    v1::JobSpec s;
    s.set_model("toy-regression");
    s.set_num_samples(samples);
    s.set_config_json("{\"train\": {\"epochs\": " + std::to_string(epochs) +
                      ", \"batch_size\": " + std::to_string(batch) + ", \"seed\": 5}}");
    s.set_min_workers(min_w);
    s.set_max_workers(max_w);
    s.set_checkpoint_dir(dir_ + "/ck");
    s.set_heartbeat_timeout_s(5);
    s.set_rendezvous_grace_s(1);
    return s;
  }
  std::string Submit(const v1::JobSpec& spec) {
    auto st = store_->Submit(spec);
    EXPECT_TRUE(st.ok()) << st.status();
    return st.ok() ? st->job_id() : "";
  }
  v1::JoinResponse Join(const std::string& worker_id, const std::string& job = "",
                        int64_t failed_round = 0, int64_t unloadable_restore_step = 0) {
    v1::JoinRequest r;
    r.set_worker_id(worker_id);
    r.set_member_key(keys_[worker_id]);
    r.set_name(worker_id);
    r.set_job_id(job);
    r.set_host("127.0.0.1");
    r.set_failed_round(failed_round);
    r.set_unloadable_restore_step(unloadable_restore_step);
    if (unloadable_restore_step > 0) r.set_reason("crc32 mismatch (test)");
    auto resp = store_->Join(r, milliseconds(0), {});
    EXPECT_TRUE(resp.ok()) << resp.status();
    if (resp.ok()) keys_[resp->worker_id()] = resp->member_key();
    return resp.ok() ? *resp : v1::JoinResponse();
  }
  // A scope of worker `w` with the member key its last Join returned.
  v1::WorkerScope Scope(const std::string& job, const std::string& w, int64_t round) {
    v1::WorkerScope s;
    s.set_job_id(job);
    s.set_worker_id(w);
    s.set_member_key(keys_[w]);
    s.set_round(round);
    return s;
  }
  StatusOr<v1::HeartbeatResponse> Beat(const std::string& job, const std::string& w, int64_t round) {
    v1::HeartbeatRequest r;
    *r.mutable_scope() = Scope(job, w, round);
    return store_->Heartbeat(r);
  }
  // Writes a checkpoint file and commits it for rank 0 `w`.
  StatusOr<v1::CommitCheckpointResponse> CommitAt(const std::string& job, const std::string& w,
                                                  int64_t round, int64_t epoch, int64_t step_in_epoch,
                                                  int64_t global_step, bool final = false) {
    const std::string path = dir_ + "/ck/" + job + "/step-" + std::to_string(global_step);
    EXPECT_TRUE(MakeDirectories(dir_ + "/ck/" + job).ok());
    EXPECT_TRUE(WriteFileAtomic(path, "checkpoint bytes " + std::to_string(global_step)).ok());
    v1::CommitCheckpointRequest req;
    *req.mutable_scope() = Scope(job, w, round);
    v1::CheckpointRef* c = req.mutable_checkpoint();
    c->set_path(path);
    c->set_size_bytes(static_cast<int64_t>(std::filesystem::file_size(path)));
    c->set_crc32(*FileCrc32(path));
    c->set_epoch(epoch);
    c->set_step_in_epoch(step_in_epoch);
    c->set_global_step(global_step);
    req.set_final(final);
    return store_->Commit(req);
  }

  std::string dir_;
  std::map<std::string, std::string> keys_;  // worker id -> the member key Join gave it
  std::chrono::steady_clock::time_point now_{std::chrono::hours(1000)};
  JobPathRoots roots_;
  int64_t compact_after_ = 2000;
  std::unique_ptr<JobStore> store_;
};

TEST_F(JobStoreTest, MalformedSpecsNameTheField) {
  struct Case {
    std::function<void(v1::JobSpec*)> mutate;
    std::string field;
  };
  const std::vector<Case> cases = {
      {[](v1::JobSpec* s) { s->set_min_workers(0); }, "spec.min_workers"},
      {[](v1::JobSpec* s) { s->set_max_workers(1); s->set_min_workers(2); }, "spec.max_workers"},
      {[](v1::JobSpec* s) { s->set_num_samples(0); }, "spec.num_samples"},
      // An epoch whose assignment would not fit one reply (20 million pairs: 78 MB).
      {[](v1::JobSpec* s) { s->set_num_samples(20'000'000); }, "spec.num_samples"},
      {[](v1::JobSpec* s) { s->set_model(""); }, "spec.model"},
      {[](v1::JobSpec* s) { s->set_num_stages(-1); }, "spec.num_stages"},
      {[](v1::JobSpec* s) { s->set_num_stages(9); }, "spec.num_stages"},
      {[](v1::JobSpec* s) { s->set_model("../x"); }, "spec.model"},
      {[](v1::JobSpec* s) { s->set_checkpoint_dir("relative/dir"); }, "spec.checkpoint_dir"},
      {[](v1::JobSpec* s) { s->set_heartbeat_timeout_s(-1); }, "spec.heartbeat_timeout_s"},
      {[](v1::JobSpec* s) { s->set_config_json("{\"train\": {\"epochs\": 0}}"); },
       "spec.config_json: train.epochs"},
      {[](v1::JobSpec* s) { s->set_config_json("{\"train\": {\"batch_size\": \"big\"}}"); },
       "spec.config_json: train.batch_size"},
      {[](v1::JobSpec* s) { s->set_config_json("{\"trian\": {}}"); }, "spec.config_json: trian"},
      {[](v1::JobSpec* s) { s->set_config_json("{not json"); }, "spec.config_json"},
      {[](v1::JobSpec* s) { s->set_num_samples(4); }, "train.batch_size"},
      // Every variable-length field is bounded before anything is journaled.
      {[](v1::JobSpec* s) { s->set_name(std::string(129, 'n')); }, "spec.name"},
      {[](v1::JobSpec* s) { s->set_model(std::string(65, 'm')); }, "spec.model"},
      {[](v1::JobSpec* s) {
         s->set_config_json("{\"train\": {}}" + std::string(1 << 20, ' '));
       }, "spec.config_json"},
      {[](v1::JobSpec* s) { s->set_model_options(std::string((64 << 10) + 1, 'o')); },
       "spec.model_options"},
      {[](v1::JobSpec* s) { s->set_data_path("/" + std::string(4096, 'd')); }, "spec.data_path"},
      {[](v1::JobSpec* s) { s->set_checkpoint_dir("/" + std::string(4096, 'c')); },
       "spec.checkpoint_dir"},
  };
  for (const Case& c : cases) {
    v1::JobSpec spec = Spec(1, 1);
    c.mutate(&spec);
    auto st = store_->Submit(spec);
    ASSERT_FALSE(st.ok()) << c.field;
    EXPECT_EQ(st.status().code(), StatusCode::kInvalidArgument) << c.field;
    EXPECT_NE(st.status().message().find(c.field), std::string::npos)
        << c.field << ": " << st.status().message();
  }
  EXPECT_TRUE(store_->List(true).empty());  // nothing was stored
  // Defaults are filled in.
  auto st = store_->Submit(Spec(2, 0));
  ASSERT_TRUE(st.ok());
  EXPECT_EQ(st->spec().max_workers(), 2);
  EXPECT_EQ(st->spec().collective_timeout_s(), 60);
  EXPECT_EQ(st->steps_per_epoch(), 5);
  EXPECT_EQ(st->total_steps(), 10);
}

// The largest epoch a spec may ask for still gives a single rank an assignment that fits
// one message (JobSpecLimits::kNumSamples).
// A newer client's fields, which this coordinator cannot bound, are not journaled: 8 MiB of
// them once made a spec that every restart had to read back.
TEST_F(JobStoreTest, UnknownSpecFieldsAreDroppedBeforeJournaling) {
  v1::JobSpec spec = Spec(1, 1);
  spec.GetReflection()->MutableUnknownFields(&spec)->AddLengthDelimited(
      999, std::string(8 << 20, 'u'));
  ASSERT_GT(spec.ByteSizeLong(), size_t{8} << 20);
  auto st = store_->Submit(spec);
  ASSERT_TRUE(st.ok()) << st.status().ToString();
  EXPECT_LT(st->spec().ByteSizeLong(), size_t{4096});
  EXPECT_EQ(st->spec().GetReflection()->GetUnknownFields(st->spec()).field_count(), 0);
  Reopen();  // what the journal holds
  auto back = store_->Get(st->job_id());
  ASSERT_TRUE(back.ok());
  EXPECT_LT(back->ByteSizeLong(), size_t{8192});
  EXPECT_EQ(back->spec().name(), spec.name());
}

// List leaves the spec's JSON fields out (a few dozen jobs of a megabyte of config each
// would otherwise overflow every client's reply); Get keeps them.
TEST_F(JobStoreTest, ListLeavesTheSpecsJsonOutAndGetKeepsIt) {
  v1::JobSpec spec = Spec(1, 1);
  spec.set_config_json("{\"train\": {\"epochs\": 2, \"batch_size\": 8}}" +
                       std::string(1000, ' '));
  spec.set_model_options("{\"input_dim\": 3}");
  auto st = store_->Submit(spec);
  ASSERT_TRUE(st.ok()) << st.status().ToString();
  const std::vector<v1::JobStatus> listed = store_->List(true);
  ASSERT_EQ(listed.size(), 1u);
  EXPECT_EQ(listed[0].job_id(), st->job_id());
  EXPECT_EQ(listed[0].spec().model(), spec.model());
  EXPECT_TRUE(listed[0].spec().config_json().empty());
  EXPECT_TRUE(listed[0].spec().model_options().empty());
  auto got = store_->Get(st->job_id());
  ASSERT_TRUE(got.ok());
  EXPECT_EQ(got->spec().config_json(), spec.config_json());
  EXPECT_EQ(got->spec().model_options(), spec.model_options());
}

TEST_F(JobStoreTest, TheLargestEpochsAssignmentFitsOneMessage) {
  const std::string job = Submit(Spec(1, 1, JobSpecLimits::kNumSamples, 8, 1));
  ASSERT_EQ(Join("a").outcome(), v1::JoinResponse::ASSIGNED);
  v1::GetAssignmentRequest req;
  *req.mutable_scope() = Scope(job, "a", 1);
  req.set_epoch(0);
  auto asg = store_->GetAssignment(req);
  ASSERT_TRUE(asg.ok()) << asg.status();
  ASSERT_EQ(asg->steps_size(), JobSpecLimits::kNumSamples / 8);
  const size_t bytes = asg->ByteSizeLong();
  std::printf("assignment of %lld pairs to one rank: %.1f MiB\n",
              static_cast<long long>(JobSpecLimits::kNumSamples), bytes / 1048576.0);
  EXPECT_LT(bytes, 64u << 20);
}

TEST_F(JobStoreTest, RoundWaitsForTheGraceBetweenMinAndMax) {
  const std::string job = Submit(Spec(2, 3));
  EXPECT_EQ(Join("a").outcome(), v1::JoinResponse::WAIT);
  EXPECT_EQ(Join("b").outcome(), v1::JoinResponse::WAIT);  // min reached, grace running
  Advance(0.5);
  store_->Tick();
  EXPECT_EQ(Join("a").outcome(), v1::JoinResponse::WAIT);
  Advance(0.6);
  store_->Tick();
  v1::JoinResponse a = Join("a");
  ASSERT_EQ(a.outcome(), v1::JoinResponse::ASSIGNED);
  EXPECT_EQ(a.round(), 1);
  EXPECT_EQ(a.world_size(), 2);
  EXPECT_EQ(a.rank(), 0);
  EXPECT_EQ(Join("b").rank(), 1);
  EXPECT_TRUE(a.restore().path().empty());
  EXPECT_EQ(store_->Get(job)->state(), v1::JOB_RUNNING);
}

TEST_F(JobStoreTest, RoundStartsAtOnceWithMaxWorkers) {
  Submit(Spec(1, 2));
  Join("a");
  v1::JoinResponse b = Join("b");
  ASSERT_EQ(b.outcome(), v1::JoinResponse::ASSIGNED);
  EXPECT_EQ(b.world_size(), 2);
  // A third worker has no job to serve (max reached, no other job).
  EXPECT_EQ(Join("c").outcome(), v1::JoinResponse::NO_JOB);
}

TEST_F(JobStoreTest, MissedHeartbeatEndsTheRoundAndSurvivorsReform) {
  const std::string job = Submit(Spec(1, 2));
  Join("a");
  ASSERT_EQ(Join("b").outcome(), v1::JoinResponse::ASSIGNED);
  ASSERT_TRUE(Beat(job, "a", 1).ok());
  Advance(3);
  ASSERT_TRUE(Beat(job, "a", 1).ok());  // a keeps beating, b goes silent
  Advance(3);
  store_->Tick();  // b is past its 5 s deadline
  auto stale = Beat(job, "a", 1);
  ASSERT_FALSE(stale.ok());
  EXPECT_EQ(stale.status().code(), StatusCode::kAborted);
  EXPECT_NE(stale.status().message().find("stale round 1"), std::string::npos);
  v1::JoinResponse a = Join("a", job, /*failed_round=*/1);
  ASSERT_EQ(a.outcome(), v1::JoinResponse::ASSIGNED);  // survivors known: no grace wait
  EXPECT_EQ(a.round(), 2);
  EXPECT_EQ(a.world_size(), 1);
  EXPECT_EQ(store_->Get(job)->rounds_started(), 2);
}

// A worker id is bound to the caller Join gave it to: another holder of the worker token who
// names it (to abandon the round as that worker, heartbeat for it, make it leave, or use its
// store) without its member key is PERMISSION_DENIED and changes nothing.
TEST_F(JobStoreTest, AWorkerIdOpensNothingWithoutItsMemberKey) {
  const std::string job = Submit(Spec(1, 1));
  const v1::JoinResponse a = Join("");  // the coordinator picks the id
  ASSERT_EQ(a.outcome(), v1::JoinResponse::ASSIGNED);
  ASSERT_FALSE(a.worker_id().empty());
  ASSERT_EQ(a.member_key().size(), 64u);  // 32 random bytes, hex
  const std::string id = a.worker_id();
  for (const std::string& key : {std::string(), std::string(64, '0'), a.member_key() + "x"}) {
    SCOPED_TRACE(key.empty() ? "no key" : key);
    v1::JoinRequest impostor;
    impostor.set_worker_id(id);
    impostor.set_member_key(key);
    impostor.set_job_id(job);
    impostor.set_failed_round(a.round());  // would end the round for everyone
    EXPECT_EQ(store_->Join(impostor, milliseconds(0), {}).status().code(),
              StatusCode::kPermissionDenied);
    v1::WorkerScope scope = Scope(job, id, a.round());
    scope.set_member_key(key);
    v1::HeartbeatRequest beat;
    *beat.mutable_scope() = scope;
    EXPECT_EQ(store_->Heartbeat(beat).status().code(), StatusCode::kPermissionDenied);
    v1::GetAssignmentRequest get;
    *get.mutable_scope() = scope;
    EXPECT_EQ(store_->GetAssignment(get).status().code(), StatusCode::kPermissionDenied);
    EXPECT_EQ(store_->StoreScope(scope).status().code(), StatusCode::kPermissionDenied);
    v1::LeaveRequest leave;
    *leave.mutable_scope() = scope;
    const Status left = store_->Leave(leave);
    EXPECT_EQ(left.code(), StatusCode::kPermissionDenied);
    EXPECT_EQ(left.message().find(a.member_key()), std::string::npos) << left;
  }
  // The round is intact and the member, with its key, still in it.
  auto st = store_->Get(job);
  ASSERT_TRUE(st.ok()) << st.status();
  EXPECT_EQ(st->round(), a.round());
  ASSERT_EQ(st->members_size(), 1);
  EXPECT_EQ(st->members(0).worker_id(), id);
  EXPECT_TRUE(Beat(job, id, a.round()).ok());
  v1::GetAssignmentRequest get;
  *get.mutable_scope() = Scope(job, id, a.round());
  EXPECT_TRUE(store_->GetAssignment(get).ok());
  // After a restart the coordinator knows no key: the worker takes its id back with a new one.
  Reopen();
  const v1::JoinResponse again = Join(id, job);
  EXPECT_EQ(again.worker_id(), id);
  EXPECT_FALSE(again.member_key().empty());
  EXPECT_NE(again.member_key(), a.member_key());
}

TEST_F(JobStoreTest, StaleRoundsAndStrangersAreRefused) {
  const std::string job = Submit(Spec(1, 1));
  ASSERT_EQ(Join("a").outcome(), v1::JoinResponse::ASSIGNED);
  v1::GetAssignmentRequest req;
  req.set_epoch(0);
  for (int64_t round : {0, 2}) {
    *req.mutable_scope() = Scope(job, "a", round);
    auto r = store_->GetAssignment(req);
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.status().code(), StatusCode::kAborted) << round;
  }
  *req.mutable_scope() = Scope(job, "stranger", 1);
  EXPECT_EQ(store_->GetAssignment(req).status().code(), StatusCode::kAborted);
  *req.mutable_scope() = Scope(job, "a", 1);
  ASSERT_TRUE(store_->GetAssignment(req).ok());
  // The round ends (a joins again): its scope, store included, is stale.
  auto scope = store_->StoreScope(Scope(job, "a", 1));
  ASSERT_TRUE(scope.ok());
  ASSERT_TRUE(store_->round_store().Set(*scope, "k", "v").ok());
  ASSERT_EQ(Join("a", job, 1).round(), 2);
  EXPECT_EQ(store_->GetAssignment(req).status().code(), StatusCode::kAborted);
  EXPECT_EQ(store_->StoreScope(Scope(job, "a", 1)).status().code(), StatusCode::kAborted);
  EXPECT_EQ(store_->round_store().Set(*scope, "k", "v").code(), StatusCode::kAborted);
}

TEST_F(JobStoreTest, AssignmentsCoverEachStepOnceAndResumeAfterACheckpoint) {
  const std::string job = Submit(Spec(1, 2, /*samples=*/37, /*batch=*/8, /*epochs=*/2));
  Join("a");
  ASSERT_EQ(Join("b").world_size(), 2);
  std::set<int64_t> all;
  for (const char* w : {"a", "b"}) {
    v1::GetAssignmentRequest req;
    *req.mutable_scope() = Scope(job, w, 1);
    req.set_epoch(0);
    auto asg = store_->GetAssignment(req);
    ASSERT_TRUE(asg.ok()) << asg.status();
    ASSERT_EQ(asg->steps_size(), 5);
    EXPECT_EQ(asg->steps(4).global_count(), 5);
    for (const auto& s : asg->steps()) {
      for (int64_t id : s.sample_ids()) EXPECT_TRUE(all.insert(id).second) << id;
    }
  }
  EXPECT_EQ(all.size(), 37u);
  // Rank 0 commits after step 3 of epoch 0; a later round starts there.
  ASSERT_TRUE(CommitAt(job, "a", 1, 0, 3, 3).ok());
  v1::LeaveRequest leave;
  *leave.mutable_scope() = Scope(job, "b", 1);
  leave.set_reason("test");
  ASSERT_TRUE(store_->Leave(leave).ok());
  v1::JoinResponse a = Join("a", job, 1);
  ASSERT_EQ(a.outcome(), v1::JoinResponse::ASSIGNED);
  EXPECT_EQ(a.restore().global_step(), 3);
  v1::GetAssignmentRequest req;
  *req.mutable_scope() = Scope(job, "a", 2);
  req.set_epoch(0);
  auto asg = store_->GetAssignment(req);
  ASSERT_TRUE(asg.ok());
  EXPECT_EQ(asg->first_step(), 3);
  ASSERT_EQ(asg->steps_size(), 2);
  EXPECT_EQ(asg->steps(0).sample_ids_size(), 8);  // the whole batch for the single rank
}

TEST_F(JobStoreTest, CommitsAreValidated) {
  const std::string job = Submit(Spec(2, 2));
  Join("a");
  Join("b");
  auto by_rank1 = CommitAt(job, "b", 1, 0, 2, 2);
  EXPECT_EQ(by_rank1.status().code(), StatusCode::kFailedPrecondition);
  auto mismatch = CommitAt(job, "a", 1, 0, 3, 2);
  EXPECT_EQ(mismatch.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(mismatch.status().message().find("checkpoint.epoch/step_in_epoch"), std::string::npos);
  auto not_final = CommitAt(job, "a", 1, 2, 0, 10, /*final=*/false);
  EXPECT_EQ(not_final.status().code(), StatusCode::kInvalidArgument);
  v1::CommitCheckpointRequest outside;
  *outside.mutable_scope() = Scope(job, "a", 1);
  outside.mutable_checkpoint()->set_path("/etc/passwd");
  outside.mutable_checkpoint()->set_global_step(1);
  EXPECT_EQ(store_->Commit(outside).status().code(), StatusCode::kInvalidArgument);
  v1::CommitCheckpointRequest missing = outside;
  missing.mutable_checkpoint()->set_path(dir_ + "/ck/" + job + "/nothing-here");
  missing.mutable_checkpoint()->set_epoch(0);
  missing.mutable_checkpoint()->set_step_in_epoch(1);
  EXPECT_EQ(store_->Commit(missing).status().code(), StatusCode::kNotFound);
  ASSERT_TRUE(CommitAt(job, "a", 1, 0, 2, 2).ok());
  EXPECT_EQ(CommitAt(job, "a", 1, 0, 1, 1).status().code(), StatusCode::kFailedPrecondition);
  ASSERT_TRUE(CommitAt(job, "a", 1, 1, 0, 5).ok());
  auto third = CommitAt(job, "a", 1, 1, 2, 7);
  ASSERT_TRUE(third.ok());
  ASSERT_EQ(third->release_paths_size(), 1);  // keep_checkpoints = 2
  EXPECT_NE(third->release_paths(0).find("step-2"), std::string::npos);
  ASSERT_TRUE(CommitAt(job, "a", 1, 2, 0, 10, /*final=*/true).ok());
  auto st = store_->Get(job);
  EXPECT_EQ(st->state(), v1::JOB_SUCCEEDED);
  EXPECT_EQ(st->last_checkpoint().global_step(), 10);
  auto hb = Beat(job, "b", 1);  // rank 1 learns that the job is done
  ASSERT_TRUE(hb.ok());
  EXPECT_EQ(hb->job_state(), v1::JOB_SUCCEEDED);
}

TEST_F(JobStoreTest, WaitingWorkersJoinAtTheNextCheckpoint) {
  const std::string job = Submit(Spec(1, 2));
  ASSERT_EQ(Join("a").outcome(), v1::JoinResponse::WAIT);
  Advance(1.1);
  store_->Tick();
  ASSERT_EQ(Join("a").world_size(), 1);
  EXPECT_EQ(Join("b", job).outcome(), v1::JoinResponse::WAIT);  // round 1 is running
  auto c = CommitAt(job, "a", 1, 0, 2, 2);
  ASSERT_TRUE(c.ok());
  EXPECT_TRUE(c->round_ended());
  v1::JoinResponse a = Join("a", job, 1);
  ASSERT_EQ(a.outcome(), v1::JoinResponse::ASSIGNED);
  EXPECT_EQ(a.round(), 2);
  EXPECT_EQ(a.world_size(), 2);
  EXPECT_EQ(a.restore().global_step(), 2);
}

// A job of two stages (issue 18): one schedule of both stages' epochs, the round ended by
// the first stage's last commit (not a failure: max_rounds 1 still lets the second stage's
// round start), the next round restoring that checkpoint, and the second stage's epochs in
// the first stage's sample order (what `noctua train --local` trains each stage on).
TEST_F(JobStoreTest, AStageEndsItsRoundAndTheNextStageTrainsTheSameOrderFromItsCheckpoint) {
  v1::JobSpec spec = Spec(2, 2, /*samples=*/37, /*batch=*/8, /*epochs=*/2);
  spec.set_num_stages(2);
  spec.set_max_rounds(1);
  const std::string job = Submit(spec);
  Join("a");
  ASSERT_EQ(Join("b").world_size(), 2);
  StatusOr<v1::JobStatus> st = store_->Get(job);
  ASSERT_TRUE(st.ok());
  EXPECT_EQ(st->spec().num_stages(), 2);
  EXPECT_EQ(st->total_steps(), 2 * 2 * 5);  // 2 stages of 2 epochs of 5 steps
  EXPECT_EQ(st->stage(), 0);
  // Every rank's sample ids of each step of an epoch, in round `round`.
  auto ids_of = [&](int64_t round, int64_t epoch) {
    std::vector<std::vector<int64_t>> out;
    for (const char* w : {"a", "b"}) {
      v1::GetAssignmentRequest req;
      *req.mutable_scope() = Scope(job, w, round);
      req.set_epoch(epoch);
      auto asg = store_->GetAssignment(req);
      EXPECT_TRUE(asg.ok()) << asg.status();
      if (!asg.ok()) continue;
      for (const auto& step : asg->steps()) {
        out.emplace_back(step.sample_ids().begin(), step.sample_ids().end());
      }
    }
    return out;
  };
  const auto epoch0 = ids_of(1, 0), epoch1 = ids_of(1, 1);
  ASSERT_EQ(epoch0.size(), 10u);
  EXPECT_NE(epoch0, epoch1);
  auto mid = CommitAt(job, "a", 1, 1, 0, 5);
  ASSERT_TRUE(mid.ok()) << mid.status();
  EXPECT_FALSE(mid->round_ended());
  // The stage's end is not the job's: marking it final is refused.
  EXPECT_EQ(CommitAt(job, "a", 1, 2, 0, 10, /*final=*/true).status().code(),
            StatusCode::kInvalidArgument);
  auto end = CommitAt(job, "a", 1, 2, 0, 10);
  ASSERT_TRUE(end.ok()) << end.status();
  EXPECT_TRUE(end->round_ended());
  EXPECT_EQ(Beat(job, "b", 1).status().code(), StatusCode::kAborted);  // round 1 is over
  st = store_->Get(job);
  EXPECT_EQ(st->stage(), 1);
  EXPECT_EQ(st->state(), v1::JOB_PENDING);

  Join("a", job);
  v1::JoinResponse b = Join("b", job);
  ASSERT_EQ(b.outcome(), v1::JoinResponse::ASSIGNED) << st->message();
  EXPECT_EQ(b.round(), 2);
  EXPECT_EQ(b.restore().global_step(), 10);
  EXPECT_EQ(b.restore().epoch(), 2);
  EXPECT_EQ(ids_of(2, 2), epoch0);
  EXPECT_EQ(ids_of(2, 3), epoch1);
  ASSERT_TRUE(CommitAt(job, "a", 2, 4, 0, 20, /*final=*/true).ok());
  st = store_->Get(job);
  EXPECT_EQ(st->state(), v1::JOB_SUCCEEDED);
  EXPECT_EQ(st->stage(), 1);
  EXPECT_EQ(st->rounds_started(), 2);
}

TEST_F(JobStoreTest, RestartResumesFromTheJournal) {
  const std::string job = Submit(Spec(1, 1));
  ASSERT_EQ(Join("a").outcome(), v1::JoinResponse::ASSIGNED);
  ASSERT_TRUE(CommitAt(job, "a", 1, 0, 3, 3).ok());
  ASSERT_TRUE(CommitAt(job, "a", 1, 1, 0, 5).ok());
  Reopen();  // the coordinator restarts on the same state
  auto st = store_->Get(job);
  ASSERT_TRUE(st.ok());
  EXPECT_EQ(st->state(), v1::JOB_PENDING);
  EXPECT_EQ(st->round(), 1);
  EXPECT_EQ(st->last_checkpoint().global_step(), 5);
  EXPECT_EQ(st->spec().num_samples(), 40);
  // Old-round calls are refused; the worker joins again and resumes from step 5.
  EXPECT_EQ(Beat(job, "a", 1).status().code(), StatusCode::kAborted);
  v1::JoinResponse a = Join("a", job);
  ASSERT_EQ(a.outcome(), v1::JoinResponse::ASSIGNED);
  EXPECT_EQ(a.round(), 2);
  EXPECT_EQ(a.restore().global_step(), 5);
  EXPECT_EQ(a.restore().epoch(), 1);
  // New submissions continue the numbering.
  EXPECT_EQ(Submit(Spec(1, 1)), "job-000002");
  Reopen();
  EXPECT_EQ(store_->Get(job)->round(), 2);
}

// --data-root / --checkpoint-root: paths outside (also through "..", or a sibling that
// shares the root's prefix) are PERMISSION_DENIED and journal nothing; paths inside pass.
TEST_F(JobStoreTest, PathsOutsideTheConfiguredRootsAreRefusedBeforeJournaling) {
  roots_ = {dir_ + "/data", dir_ + "/ck"};
  Reopen();
  auto spec_with = [&](const std::string& data, const std::string& ck) {
    v1::JobSpec s = Spec(1, 1);
    s.set_data_path(data);
    s.set_checkpoint_dir(ck);
    return s;
  };
  const std::string ok_data = dir_ + "/data/world-a";
  const struct {
    std::string data, ck, field;
  } bad[] = {
      {ok_data, "/", "checkpoint_dir"},
      {ok_data, dir_ + "/ck/../../..", "checkpoint_dir"},
      {ok_data, dir_ + "/ck-other", "checkpoint_dir"},
      {"../../..", dir_ + "/ck", "data_path"},
      {dir_ + "/data/../state", dir_ + "/ck", "data_path"},
  };
  for (const auto& b : bad) {
    SCOPED_TRACE(b.data + " | " + b.ck);
    auto st = store_->Submit(spec_with(b.data, b.ck));
    ASSERT_FALSE(st.ok());
    EXPECT_EQ(st.status().code(), StatusCode::kPermissionDenied);
    EXPECT_NE(st.status().message().find("spec." + b.field), std::string::npos) << st.status();
  }
  EXPECT_EQ(store_->List(true).size(), 0u);
  EXPECT_EQ(Submit(spec_with(ok_data, dir_ + "/ck/./job-a/")), "job-000001");
  EXPECT_EQ(Submit(spec_with(dir_ + "/data", dir_ + "/ck")), "job-000002");
  Reopen();  // journaled jobs are not checked again
  EXPECT_EQ(store_->List(true).size(), 2u);
}

// Cuts the journal's last record, as a crash right after the one before it would have.
void DropLastJournalRecord(const std::string& log_path) {
  std::string data = *ReadFileToString(log_path);
  size_t pos = 0, last = 0;
  while (pos + 8 <= data.size()) {
    uint32_t len = 0;
    for (int i = 0; i < 4; ++i) len |= static_cast<uint32_t>(static_cast<unsigned char>(data[pos + i])) << (8 * i);
    last = pos;
    pos += 8 + len;
  }
  ASSERT_EQ(pos, data.size());
  ASSERT_TRUE(WriteFileAtomic(log_path, data.substr(0, last)).ok());
}

TEST_F(JobStoreTest, RestartFinishesAJobWhoseFinalCommitWasTheLastRecord) {
  const std::string job = Submit(Spec(1, 1));
  ASSERT_EQ(Join("a").outcome(), v1::JoinResponse::ASSIGNED);
  ASSERT_TRUE(CommitAt(job, "a", 1, 1, 0, 5).ok());
  ASSERT_TRUE(CommitAt(job, "a", 1, 2, 0, 10, /*final=*/true).ok());
  ASSERT_EQ(store_->Get(job)->state(), v1::JOB_SUCCEEDED);
  store_.reset();
  DropLastJournalRecord(dir_ + "/state/journal.log");  // the SUCCEEDED record
  Reopen();
  auto st = store_->Get(job);
  ASSERT_TRUE(st.ok());
  EXPECT_EQ(st->state(), v1::JOB_SUCCEEDED);
  EXPECT_NE(st->message().find("finished on restart"), std::string::npos) << st->message();
  EXPECT_EQ(st->last_checkpoint().global_step(), 10);
  Reopen();  // and the finish was journaled: it holds without being redone
  EXPECT_EQ(store_->Get(job)->state(), v1::JOB_SUCCEEDED);

  // A job whose last commit was not the final one still resumes.
  const std::string other = Submit(Spec(1, 1));
  ASSERT_EQ(Join("b").outcome(), v1::JoinResponse::ASSIGNED);
  ASSERT_TRUE(CommitAt(other, "b", 1, 1, 0, 5).ok());
  Reopen();
  EXPECT_EQ(store_->Get(other)->state(), v1::JOB_PENDING);
}

// kill -9 of the coordinator between any two records of a job's life: every record is
// fsynced before it takes effect, so a crash leaves the journal cut after some record. From
// each cut, the replayed job is never FAILED, never lost once its Submit was journaled, and a
// worker that joins then can finish it from the checkpoint the cut kept.
TEST_F(JobStoreTest, AJournalCutAfterAnyRecordReplaysToAJobAWorkerCanFinish) {
  const std::string job = Submit(Spec(1, 1));  // 10 steps: 5 a epoch, 2 epochs
  ASSERT_EQ(Join("a").outcome(), v1::JoinResponse::ASSIGNED);
  ASSERT_TRUE(Beat(job, "a", 1).ok());
  ASSERT_TRUE(CommitAt(job, "a", 1, 0, 2, 2).ok());
  ASSERT_TRUE(CommitAt(job, "a", 1, 1, 0, 5).ok());
  ASSERT_TRUE(CommitAt(job, "a", 1, 1, 2, 7).ok());
  ASSERT_TRUE(CommitAt(job, "a", 1, 2, 0, 10, /*final=*/true).ok());
  ASSERT_EQ(store_->Get(job)->state(), v1::JOB_SUCCEEDED);
  store_.reset();
  const std::string journal = *ReadFileToString(dir_ + "/state/journal.log");
  std::vector<size_t> ends = {0};  // where each record ends (the journal's framing)
  for (size_t pos = 0; pos + 8 <= journal.size();) {
    uint32_t len = 0;
    for (int i = 0; i < 4; ++i) {
      len |= static_cast<uint32_t>(static_cast<unsigned char>(journal[pos + i])) << (8 * i);
    }
    pos += 8 + len;
    ends.push_back(pos);
  }
  ASSERT_EQ(ends.back(), journal.size());
  ASSERT_GE(ends.size(), 7u);  // submit, a round, four commits, success at least

  const std::string full_state = dir_ + "/state";
  for (size_t cut = 1; cut < ends.size(); ++cut) {
    SCOPED_TRACE("journal cut after record " + std::to_string(cut) + " of " +
                 std::to_string(ends.size() - 1));
    const std::string state = dir_ + "/state-cut-" + std::to_string(cut);
    ASSERT_TRUE(MakeDirectories(state).ok());
    ASSERT_TRUE(WriteFileAtomic(state + "/journal.log", journal.substr(0, ends[cut])).ok());
    store_.reset();
    JobStoreOptions o;
    o.state_dir = state;
    o.clock = [this] { return now_; };
    auto opened = JobStore::Open(o);
    ASSERT_TRUE(opened.ok()) << opened.status();
    store_ = std::move(*opened);
    auto st = store_->Get(job);
    ASSERT_TRUE(st.ok()) << st.status();  // the first record is the Submit
    ASSERT_NE(st->state(), v1::JOB_FAILED) << st->message();
    std::printf("cut after record %zu: %s at checkpoint step %lld\n", cut,
                v1::JobState_Name(st->state()).c_str(),
                static_cast<long long>(st->last_checkpoint().global_step()));
    if (st->state() == v1::JOB_SUCCEEDED) {
      EXPECT_EQ(st->last_checkpoint().global_step(), 10);
      continue;
    }
    Advance(10);  // the old round's member is gone: its heartbeat deadline passes
    keys_.erase("z");
    v1::JoinResponse z = Join("z", job);
    for (int i = 0; i < 5 && z.outcome() == v1::JoinResponse::WAIT; ++i) {
      Advance(2);
      z = Join(z.worker_id(), job);
    }
    ASSERT_EQ(z.outcome(), v1::JoinResponse::ASSIGNED);
    const int64_t restore = z.restore().path().empty() ? 0 : z.restore().global_step();
    EXPECT_EQ(restore, st->last_checkpoint().path().empty() ? 0
                                                            : st->last_checkpoint().global_step());
    ASSERT_TRUE(CommitAt(job, z.worker_id(), z.round(), 2, 0, 10, /*final=*/true).ok());
    EXPECT_EQ(store_->Get(job)->state(), v1::JOB_SUCCEEDED);
  }
}

// A member that cannot load the round's restore checkpoint intact says so when it joins
// again: the checkpoint is set aside (journaled, listed in the status), the next round
// restores the commit before it, and after the last one the initial state.
TEST_F(JobStoreTest, AnUnloadableRestoreCheckpointFallsBackToTheCommitBeforeIt) {
  const std::string job = Submit(Spec(1, 1));
  ASSERT_EQ(Join("a").outcome(), v1::JoinResponse::ASSIGNED);
  ASSERT_TRUE(CommitAt(job, "a", 1, 0, 3, 3).ok());
  ASSERT_TRUE(CommitAt(job, "a", 1, 1, 0, 5).ok());
  v1::JoinResponse r2 = Join("a", job, /*failed_round=*/1);
  ASSERT_EQ(r2.outcome(), v1::JoinResponse::ASSIGNED);
  ASSERT_EQ(r2.restore().global_step(), 5);
  uint64_t cursor = 0;
  ASSERT_TRUE(store_->WatchNext(job, &cursor, milliseconds(0), {}).ok());  // the snapshot

  // A report about a step that is not the round's restore point only ends the round.
  v1::JoinResponse r3 = Join("a", job, 2, /*unloadable_restore_step=*/3);
  ASSERT_EQ(r3.round(), 3);
  EXPECT_EQ(r3.restore().global_step(), 5);
  EXPECT_EQ(store_->Get(job)->rejected_checkpoints_size(), 0);

  v1::JoinResponse r4 = Join("a", job, 3, /*unloadable_restore_step=*/5);
  ASSERT_EQ(r4.outcome(), v1::JoinResponse::ASSIGNED);
  EXPECT_EQ(r4.restore().global_step(), 3);
  EXPECT_EQ(r4.restore().epoch(), 0);
  auto st = store_->Get(job);
  ASSERT_TRUE(st.ok());
  EXPECT_EQ(st->last_checkpoint().global_step(), 3);
  EXPECT_EQ(st->global_step(), 3);
  ASSERT_EQ(st->rejected_checkpoints_size(), 1);
  EXPECT_EQ(st->rejected_checkpoints(0).checkpoint().global_step(), 5);
  EXPECT_EQ(st->rejected_checkpoints(0).reported_by(), "a");
  EXPECT_NE(st->rejected_checkpoints(0).reason().find("crc32"), std::string::npos);
  auto events = store_->WatchNext(job, &cursor, milliseconds(0), {});
  ASSERT_TRUE(events.ok());
  bool told = false;
  for (const v1::JobEvent& e : *events) {
    told |= e.text().find("checkpoint step 5 set aside") != std::string::npos &&
            e.text().find("restores step 3") != std::string::npos;
  }
  EXPECT_TRUE(told);

  // The rejection survives a restart, from the log and from a compacted snapshot.
  int rejections = 1;
  for (int64_t compact : {int64_t{2000}, int64_t{1}}) {
    compact_after_ = compact;
    Reopen();
    st = store_->Get(job);
    ASSERT_TRUE(st.ok());
    EXPECT_EQ(st->last_checkpoint().global_step(), 3) << compact;
    ASSERT_EQ(st->rejected_checkpoints_size(), rejections) << compact;
    EXPECT_EQ(st->rejected_checkpoints(0).checkpoint().global_step(), 5);
    ASSERT_EQ(Join("a", job).outcome(), v1::JoinResponse::ASSIGNED);
    EXPECT_EQ(Join("a", job).restore().global_step(), 3) << compact;
    // Training goes on from step 3 and commits step 5 again (the same file name).
    const int64_t round = store_->Get(job)->round();
    ASSERT_TRUE(CommitAt(job, "a", round, 1, 0, 5).ok()) << compact;
    EXPECT_EQ(store_->Get(job)->last_checkpoint().global_step(), 5);
    ASSERT_EQ(Join("a", job, round, 5).restore().global_step(), 3);
    ++rejections;
  }

  // With no commit left, the next round starts from the initial state.
  const int64_t round = store_->Get(job)->round();
  v1::JoinResponse fresh = Join("a", job, round, 3);
  ASSERT_EQ(fresh.outcome(), v1::JoinResponse::ASSIGNED);
  EXPECT_TRUE(fresh.restore().path().empty());
  st = store_->Get(job);
  EXPECT_EQ(st->global_step(), 0);
  EXPECT_TRUE(st->last_checkpoint().path().empty());
  EXPECT_EQ(st->rejected_checkpoints_size(), 4);
}

TEST_F(JobStoreTest, CancelAndUnrunnableAndMaxWaitEndJobs) {
  const std::string a = Submit(Spec(1, 1));
  ASSERT_EQ(Join("w1", a).outcome(), v1::JoinResponse::ASSIGNED);
  auto c = store_->Cancel(a, "no longer needed");
  ASSERT_TRUE(c.ok());
  EXPECT_EQ(c->state(), v1::JOB_CANCELLED);
  EXPECT_EQ(store_->Cancel(a, "").status().code(), StatusCode::kFailedPrecondition);
  auto hb = Beat(a, "w1", 1);
  ASSERT_TRUE(hb.ok());
  EXPECT_EQ(hb->job_state(), v1::JOB_CANCELLED);
  EXPECT_EQ(Join("w1", a).outcome(), v1::JoinResponse::JOB_FINISHED);

  const std::string b = Submit(Spec(1, 1));
  ASSERT_EQ(Join("w2", b).outcome(), v1::JoinResponse::ASSIGNED);
  v1::LeaveRequest leave;
  *leave.mutable_scope() = Scope(b, "w2", 1);
  leave.set_reason("spec.model: no model 'x'");
  leave.set_job_unrunnable(true);
  ASSERT_TRUE(store_->Leave(leave).ok());
  EXPECT_EQ(store_->Get(b)->state(), v1::JOB_FAILED);
  EXPECT_NE(store_->Get(b)->message().find("no model 'x'"), std::string::npos);

  v1::JobSpec spec = Spec(2, 2);
  spec.set_max_wait_s(10);
  const std::string d = Submit(spec);
  store_->Tick();
  Advance(11);
  store_->Tick();
  EXPECT_EQ(store_->Get(d)->state(), v1::JOB_FAILED);
  // The journal keeps every outcome.
  Reopen();
  EXPECT_EQ(store_->Get(a)->state(), v1::JOB_CANCELLED);
  EXPECT_EQ(store_->Get(b)->state(), v1::JOB_FAILED);
  EXPECT_EQ(store_->Get(d)->state(), v1::JOB_FAILED);
}

TEST_F(JobStoreTest, BlockedStoreWaitEndsWhenTheRoundEnds) {
  const std::string job = Submit(Spec(1, 1));
  ASSERT_EQ(Join("a").outcome(), v1::JoinResponse::ASSIGNED);
  auto scope = store_->StoreScope(Scope(job, "a", 1));
  ASSERT_TRUE(scope.ok());
  Status result;
  std::thread waiter([&] {
    auto r = store_->round_store().Get(*scope, "never", milliseconds(10000), {});
    result = r.status();
  });
  std::this_thread::sleep_for(milliseconds(100));
  const auto t0 = std::chrono::steady_clock::now();
  ASSERT_TRUE(store_->Cancel(job, "").ok());
  waiter.join();
  EXPECT_EQ(result.code(), StatusCode::kAborted);
  EXPECT_LT(std::chrono::steady_clock::now() - t0, milliseconds(2000));
}

TEST_F(JobStoreTest, WatchReportsEventsInOrder) {
  const std::string job = Submit(Spec(1, 1));
  uint64_t cursor = 0;
  auto first = store_->WatchNext(job, &cursor, milliseconds(0), {});
  ASSERT_TRUE(first.ok());
  ASSERT_EQ(first->size(), 1u);
  EXPECT_EQ((*first)[0].kind(), v1::JobEvent::SNAPSHOT);
  Join("a");
  auto next = store_->WatchNext(job, &cursor, milliseconds(0), {});
  ASSERT_TRUE(next.ok());
  ASSERT_FALSE(next->empty());
  EXPECT_EQ(next->back().kind(), v1::JobEvent::MEMBERSHIP);
  EXPECT_NE(next->back().text().find("round 1 started"), std::string::npos);
  EXPECT_EQ(next->back().status().state(), v1::JOB_RUNNING);
  for (int i = 1; i <= 3; ++i) {
    v1::ProgressReport p;
    *p.mutable_scope() = Scope(job, "a", 1);
    p.set_global_step(i);
    p.set_pairs(8);
    (*p.mutable_losses())["mse"] = 1.0 / i;
    ASSERT_TRUE(store_->ReportProgress(p).ok());
  }
  auto progress = store_->WatchNext(job, &cursor, milliseconds(0), {});
  ASSERT_EQ(progress->size(), 1u);  // three reports merged into the latest
  EXPECT_EQ((*progress)[0].status().global_step(), 3);
  EXPECT_DOUBLE_EQ((*progress)[0].status().losses().at("mse"), 1.0 / 3);
}

}  // namespace
}  // namespace noctua
