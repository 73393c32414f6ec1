#include "core/train/sharding.h"

#include <algorithm>

namespace noctua {
namespace {

// SplitMix64 (Steele, Lea, Flood 2014): a small generator whose output is fixed by its
// definition, unlike std::shuffle's use of a distribution.
class SplitMix64 {
 public:
  explicit SplitMix64(uint64_t state) : state_(state) {}
  uint64_t Next() {
    uint64_t z = (state_ += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
  }
  // Uniform in [0, bound), bound > 0, without modulo bias.
  uint64_t Below(uint64_t bound) {
    const uint64_t limit = UINT64_MAX - UINT64_MAX % bound;
    uint64_t x;
    do {
      x = Next();
    } while (x >= limit);
    return x % bound;
  }

 private:
  uint64_t state_;
};

}  // namespace

int64_t TrainSchedule::StepCount(int64_t step) const {
  const int64_t begin = step * global_batch;
  return std::max<int64_t>(0, std::min(num_samples, begin + global_batch) - begin);
}

std::vector<int64_t> EpochPermutation(int64_t num_samples, int64_t seed, int64_t epoch) {
  std::vector<int64_t> perm(static_cast<size_t>(num_samples));
  for (int64_t i = 0; i < num_samples; ++i) perm[static_cast<size_t>(i)] = i;
  // Mix seed and epoch through one generator step each so nearby seeds and epochs give
  // unrelated streams.
  SplitMix64 mix(static_cast<uint64_t>(seed));
  const uint64_t a = mix.Next();
  SplitMix64 mix2(a ^ (static_cast<uint64_t>(epoch) * 0xd1b54a32d192ed03ULL));
  SplitMix64 rng(mix2.Next());
  for (int64_t i = num_samples - 1; i > 0; --i) {
    const int64_t j = static_cast<int64_t>(rng.Below(static_cast<uint64_t>(i) + 1));
    std::swap(perm[static_cast<size_t>(i)], perm[static_cast<size_t>(j)]);
  }
  return perm;
}

std::pair<int64_t, int64_t> RankSlice(int64_t count, int world_size, int rank) {
  const int64_t w = world_size;
  return {count * rank / w, count * (rank + 1) / w};
}

std::vector<int64_t> StepShardIds(const std::vector<int64_t>& permutation,
                                  const TrainSchedule& schedule, int64_t step, int world_size,
                                  int rank) {
  const int64_t base = step * schedule.global_batch;
  const auto [b, e] = RankSlice(schedule.StepCount(step), world_size, rank);
  return std::vector<int64_t>(permutation.begin() + base + b, permutation.begin() + base + e);
}

}  // namespace noctua
