// Which pairs each rank trains in each step (docs/distributed.md, "Sharding").
//
// An epoch is the seeded permutation of the sample ids 0 .. num_samples-1 (EpochPermutation),
// cut into consecutive global batches of `global_batch` pairs (the last may be shorter): step
// s of the epoch trains positions [s * global_batch, ...). Each global batch is split into
// `world_size` contiguous parts whose sizes differ by at most one (RankSlice), part r for
// rank r. The global batch therefore stays the same whatever the world size, every pair is in
// exactly one step of each epoch, and after a failure the remaining steps of the epoch are
// simply split over the new world size.
// Thread-safety: pure functions.
#ifndef NOCTUA_CORE_TRAIN_SHARDING_H_
#define NOCTUA_CORE_TRAIN_SHARDING_H_

#include <cstdint>
#include <utility>
#include <vector>

namespace noctua {

struct TrainSchedule {
  int64_t num_samples = 0;
  int64_t global_batch = 1;
  int64_t epochs = 1;

  int64_t steps_per_epoch() const { return (num_samples + global_batch - 1) / global_batch; }
  int64_t total_steps() const { return epochs * steps_per_epoch(); }
  // Pairs in step `step` (0 .. steps_per_epoch-1) of any epoch.
  int64_t StepCount(int64_t step) const;
};

// The same for every platform and standard library: a SplitMix64 stream seeded from
// (seed, epoch) drives a Fisher-Yates shuffle with unbiased (rejection) bounded draws.
std::vector<int64_t> EpochPermutation(int64_t num_samples, int64_t seed, int64_t epoch);

// [begin, end) of rank `rank`'s part of a batch of `count` pairs over `world_size` ranks.
std::pair<int64_t, int64_t> RankSlice(int64_t count, int world_size, int rank);

// Rank `rank`'s sample ids for step `step`, given the epoch's permutation.
std::vector<int64_t> StepShardIds(const std::vector<int64_t>& permutation,
                                  const TrainSchedule& schedule, int64_t step, int world_size,
                                  int rank);

}  // namespace noctua

#endif  // NOCTUA_CORE_TRAIN_SHARDING_H_
