// Gloo sum all-reduce between two ranks over loopback, through the worker's CommGroup: the
// communication part of a data-parallel step (the toy model of dist_step_bench has 2.1 MB of
// gradients). Ranks are threads of this process with their own groups.
#include <thread>

#include <ATen/ATen.h>
#include <benchmark/benchmark.h>
#include <torch/csrc/distributed/c10d/HashStore.hpp>

#include "worker/process_group.h"

namespace noctua {
namespace {

void BM_GlooAllReduce2Ranks(benchmark::State& state) {
  const int64_t floats = state.range(0) / 4;
  auto store = c10::make_intrusive<c10d::HashStore>();
  std::unique_ptr<CommGroup> peer_group;
  std::thread setup([&] { peer_group = std::move(*CreateCommGroup(store, 1, 2, CommGroupOptions())); });
  auto group = std::move(*CreateCommGroup(store, 0, 2, CommGroupOptions()));
  setup.join();
  at::Tensor mine = at::ones({floats}), theirs = at::ones({floats});
  std::atomic<bool> stop{false};
  std::atomic<int64_t> requested{0}, done{0};
  // The peer mirrors every all-reduce rank 0 issues.
  std::thread peer([&] {
    int64_t n = 0;
    while (!stop) {
      if (requested.load() > n) {
        (void)WaitForWork(peer_group->AllReduceSum(theirs), {}, std::chrono::milliseconds(60000));
        ++n;
        done = n;
      } else {
        std::this_thread::yield();
      }
    }
  });
  for (auto _ : state) {
    ++requested;
    if (!WaitForWork(group->AllReduceSum(mine), {}, std::chrono::milliseconds(60000)).ok()) {
      state.SkipWithError("all-reduce failed");
    }
    while (done.load() < requested.load()) std::this_thread::yield();
  }
  stop = true;
  peer.join();
  state.SetBytesProcessed(state.iterations() * state.range(0));
}
BENCHMARK(BM_GlooAllReduce2Ranks)->Arg(4 << 10)->Arg(256 << 10)->Arg(2 << 20)->Arg(8 << 20)
    ->UseRealTime()->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace noctua

BENCHMARK_MAIN();
