// Cost of one LightGlue match (core/models/lightglue.h) with the pretrained LighterGlue of
// tools/fetch_xfeat.sh, per point count, with point pruning (the package's default) and
// without. The features are two views of one random point set (the second shifted by a few
// pixels, its descriptors perturbed), so that pruning sees matchable points as on real pairs.
// Run: MALLOC_MMAP_MAX_=0 MALLOC_TRIM_THRESHOLD_=68719476736 build/bench/lightglue_bench
#include <benchmark/benchmark.h>

#include <cstdio>
#include <cstdlib>
#include <optional>

#include <ATen/ATen.h>
#include <ATen/Parallel.h>

#include "core/models/lightglue.h"

namespace noctua {
namespace {

const LightGlue* Net() {
  static const std::optional<LightGlue> net = []() -> std::optional<LightGlue> {
    StatusOr<LightGlue> n = LightGlue::Load(DefaultLighterGlueWeightsPath(), at::kCPU);
    if (!n.ok()) {
      std::fprintf(stderr, "lightglue_bench: %s\n", n.status().ToString().c_str());
      return std::nullopt;
    }
    return std::move(*n);
  }();
  return net.has_value() ? &*net : nullptr;
}

std::pair<LightGlueFeatures, LightGlueFeatures> Views(int64_t n) {
  at::manual_seed(1);
  LightGlueFeatures a, b;
  a.width = b.width = 512;
  a.height = b.height = 384;
  a.points = at::rand({n, 2}) * at::tensor({500.0f, 372.0f}) + 6.0f;
  b.points = a.points - at::tensor({5.0f, 3.0f});
  const at::Tensor d = at::randn({n, 64});
  const at::Tensor e = d + 0.3 * at::randn({n, 64});
  a.descriptors = d / d.norm(2, {1}, /*keepdim=*/true);
  b.descriptors = e / e.norm(2, {1}, /*keepdim=*/true);
  return {a, b};
}

void BM_LighterGlueMatch(benchmark::State& state) {
  const LightGlue* net = Net();
  if (net == nullptr) {
    state.SkipWithError("no LighterGlue weights (tools/fetch_xfeat.sh)");
    return;
  }
  const auto [a, b] = Views(state.range(0));
  LightGlueParams params;
  params.width_confidence = state.range(1) != 0 ? 0.95 : -1;
  size_t matches = 0;
  for (auto _ : state) {
    StatusOr<LightGlueMatches> m = net->Match(a, b, params);
    if (!m.ok()) {
      state.SkipWithError(m.status().ToString().c_str());
      return;
    }
    matches = m->pairs.size();
    benchmark::DoNotOptimize(matches);
  }
  state.counters["matches"] = static_cast<double>(matches);
  state.counters["threads"] = at::get_num_threads();
}
BENCHMARK(BM_LighterGlueMatch)
    ->ArgNames({"points", "pruning"})
    ->ArgsProduct({{512, 1024, 2048, 4096}, {1, 0}})
    ->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace noctua

BENCHMARK_MAIN();
