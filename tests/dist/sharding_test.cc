// Sharding: every pair exactly once per epoch, equal shard sizes, seeded and per-epoch
// permutations, and re-sharding of an epoch's remaining steps over a new world size.
#include "core/train/sharding.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <set>

#include <gtest/gtest.h>

namespace noctua {
namespace {

TEST(ShardingTest, PermutationIsAPermutationSeededPerEpoch) {
  const std::vector<int64_t> a = EpochPermutation(20000, 7, 0);
  std::vector<int64_t> sorted = a;
  std::sort(sorted.begin(), sorted.end());
  for (int64_t i = 0; i < 20000; ++i) ASSERT_EQ(sorted[static_cast<size_t>(i)], i);
  EXPECT_EQ(EpochPermutation(20000, 7, 0), a);   // reproducible
  EXPECT_NE(EpochPermutation(20000, 7, 1), a);   // a new order every epoch
  EXPECT_NE(EpochPermutation(20000, 8, 0), a);   // and per seed
  // Not the identity or a rotation: few fixed points (about 1 expected).
  int fixed = 0;
  for (int64_t i = 0; i < 20000; ++i) fixed += a[static_cast<size_t>(i)] == i;
  EXPECT_LT(fixed, 10);
}

TEST(ShardingTest, PermutationLooksUniform) {
  // Position of element 0 over many seeds: each of 8 positions about 1/8 of the time.
  std::map<int64_t, int> where;
  const int trials = 8000;
  for (int s = 0; s < trials; ++s) {
    const auto p = EpochPermutation(8, s, 3);
    where[std::find(p.begin(), p.end(), 0) - p.begin()]++;
  }
  for (int pos = 0; pos < 8; ++pos) {
    EXPECT_NEAR(where[pos], trials / 8.0, 5 * std::sqrt(trials / 8.0)) << pos;
  }
}

TEST(ShardingTest, EverySampleOnceAcrossRanksAndStepsWithEqualShards) {
  for (int64_t n : {1, 7, 100, 1001}) {
    for (int64_t batch : {1, 3, 16}) {
      if (batch > n) continue;
      for (int world : {1, 2, 3, 5}) {
        TrainSchedule sched{n, batch, 1};
        const auto perm = EpochPermutation(n, 42, 0);
        std::vector<int> seen(static_cast<size_t>(n), 0);
        for (int64_t s = 0; s < sched.steps_per_epoch(); ++s) {
          int64_t total = 0;
          size_t lo = SIZE_MAX, hi = 0;
          for (int r = 0; r < world; ++r) {
            const auto ids = StepShardIds(perm, sched, s, world, r);
            lo = std::min(lo, ids.size());
            hi = std::max(hi, ids.size());
            total += static_cast<int64_t>(ids.size());
            for (int64_t id : ids) seen[static_cast<size_t>(id)]++;
          }
          EXPECT_EQ(total, sched.StepCount(s));
          EXPECT_LE(hi - lo, 1u) << "n=" << n << " batch=" << batch << " world=" << world;
        }
        for (int64_t i = 0; i < n; ++i) ASSERT_EQ(seen[static_cast<size_t>(i)], 1) << i;
      }
    }
  }
}

TEST(ShardingTest, GlobalBatchIsTheSameWhateverTheWorldSize) {
  TrainSchedule sched{1000, 24, 3};
  EXPECT_EQ(sched.steps_per_epoch(), 42);
  EXPECT_EQ(sched.total_steps(), 126);
  EXPECT_EQ(sched.StepCount(41), 1000 - 41 * 24);
  const auto perm = EpochPermutation(1000, 1, 2);
  for (int64_t s : {0, 17, 41}) {
    std::set<int64_t> two, three;
    for (int r = 0; r < 2; ++r)
      for (int64_t id : StepShardIds(perm, sched, s, 2, r)) two.insert(id);
    for (int r = 0; r < 3; ++r)
      for (int64_t id : StepShardIds(perm, sched, s, 3, r)) three.insert(id);
    EXPECT_EQ(two, three) << "step " << s;  // same pairs in the step, split differently
  }
}

TEST(ShardingTest, ReshardingTheRestOfAnEpochAfterAFailure) {
  // Steps 0..9 with 3 ranks, then (one died) steps 10.. with 2: still each pair once.
  TrainSchedule sched{500, 20, 1};
  const auto perm = EpochPermutation(500, 9, 0);
  std::vector<int> seen(500, 0);
  for (int64_t s = 0; s < sched.steps_per_epoch(); ++s) {
    const int world = s < 10 ? 3 : 2;
    for (int r = 0; r < world; ++r)
      for (int64_t id : StepShardIds(perm, sched, s, world, r)) seen[static_cast<size_t>(id)]++;
  }
  for (int v : seen) ASSERT_EQ(v, 1);
}

TEST(ShardingTest, RankSliceSplitsEvenly) {
  using Range = std::pair<int64_t, int64_t>;
  EXPECT_EQ(RankSlice(10, 3, 0), Range(0, 3));
  EXPECT_EQ(RankSlice(10, 3, 1), Range(3, 6));
  EXPECT_EQ(RankSlice(10, 3, 2), Range(6, 10));
  EXPECT_EQ(RankSlice(1, 3, 0).second - RankSlice(1, 3, 0).first, 0);  // a rank may get none
}

}  // namespace
}  // namespace noctua
