// Validation of a submitted JobSpec: defaults filled in, every problem an INVALID_ARGUMENT
// naming the field ("spec.min_workers: must be >= 1", "spec.config_json: train.epochs: ...").
// Thread-safety: pure functions.
#ifndef NOCTUA_SERVER_COORDINATOR_JOB_SPEC_H_
#define NOCTUA_SERVER_COORDINATOR_JOB_SPEC_H_

#include <cstdint>
#include <string>

#include "core/util/status.h"
#include "noctua/v1/jobs.pb.h"
#include "core/train/sharding.h"

namespace noctua {

// What the coordinator derives from a spec's config: the step schedule (every stage's epochs
// one after another), the seed and the stages.
struct JobPlan {
  TrainSchedule schedule;  // num_stages * epochs_per_stage epochs
  int64_t seed = 0;
  int num_stages = 1;
  int64_t epochs_per_stage = 1;  // train.epochs

  int64_t stage_steps() const { return epochs_per_stage * schedule.steps_per_epoch(); }
  // The stage that global step `global_step` (steps taken) is in: 0 .. num_stages - 1.
  int StageOf(int64_t global_step) const {
    const int64_t s = global_step / stage_steps();
    return static_cast<int>(s < num_stages ? s : num_stages - 1);
  }
  // Stages finished once `global_step` steps are taken (the last counts once the job is done).
  int StagesDone(int64_t global_step) const {
    const int64_t s = global_step / stage_steps();
    return static_cast<int>(s < num_stages ? s : num_stages);
  }
};

// Upper bounds of a spec's variable-length fields. The spec is journaled before the job
// exists and read back on every restart, so each field is bounded well below the journal's
// record limit (Journal::kMaxRecordBytes) instead of only by the RPC's message size.
struct JobSpecLimits {
  static constexpr size_t kName = 128;
  static constexpr size_t kModel = 64;
  static constexpr size_t kConfigJson = 1 << 20;
  static constexpr size_t kModelOptions = 64 << 10;  // a few paths and numbers
  static constexpr size_t kPath = 4096;  // data_path, checkpoint_dir (PATH_MAX)
  // One GetAssignment reply holds a rank's sample ids for the rest of an epoch (at most 4
  // bytes each as varints below 2^28, plus a few a step): a single rank's share of 4 million
  // pairs is 18 MiB (JobStoreTest), well inside the 64 MiB message limit; 20 million would not fit
  // (78 MB) and would be built under the coordinator's lock. Larger epochs need assignments
  // sent in pages or as (seed, range), which the protocol does not have yet.
  static constexpr int64_t kNumSamples = 4'000'000;
  static constexpr int kNumStages = 8;
};

// Returns the effective spec (zeros replaced by the documented defaults) and its plan. Fields
// this coordinator does not know (a newer client's) are dropped, not journaled: the effective
// spec the client gets back shows what was kept.
StatusOr<v1::JobSpec> ValidateJobSpec(const v1::JobSpec& spec, JobPlan* plan);

// Where a spec's paths may point (noctua-coordinator --data-root / --checkpoint-root): an
// empty root leaves that path unconfined (as does an empty data_path: a model without data).
// A confined path must be absolute and, after
// lexical normalisation ("a/./b/../c" is "a/c"), lie inside its root; otherwise
// PERMISSION_DENIED naming the field and the root. Symbolic links inside a root are the
// operator's and are not followed (the coordinator need not see the workers' storage).
struct JobPathRoots {
  std::string data;        // spec.data_path
  std::string checkpoint;  // spec.checkpoint_dir
};
Status CheckJobPaths(const v1::JobSpec& spec, const JobPathRoots& roots);

}  // namespace noctua

#endif  // NOCTUA_SERVER_COORDINATOR_JOB_SPEC_H_
