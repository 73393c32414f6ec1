// Cost of the pretrained ALIKED row's two networks (tools/fetch_lightglue.sh): ALIKED's dense
// maps alone (core/models/aliked.h: the encoder with its deformable blocks, the aggregation and
// the score head) and the whole detection (the maps, NMS, soft-argmax and the SDDH descriptors
// of at most 1024 keypoints) per image size, and one match by the LightGlue for ALIKED per
// point count, with the package's defaults (point pruning and early stopping) and with both
// off. The image is seeded noise; the features are two views of one random point set, as in
// disk_bench.cc.
// Run: OMP_NUM_THREADS=1 MALLOC_MMAP_MAX_=0 MALLOC_TRIM_THRESHOLD_=68719476736 \
//        build/bench/aliked_bench
#include <benchmark/benchmark.h>

#include <cstdio>
#include <optional>
#include <string>

#include <ATen/ATen.h>
#include <ATen/Parallel.h>

#include "core/models/aliked.h"
#include "core/models/lightglue.h"

namespace noctua {
namespace {

template <typename Net>
const Net* Loaded(const std::string& path) {
  static const std::optional<Net> net = [&]() -> std::optional<Net> {
    StatusOr<Net> n = Net::Load(path, at::kCPU);
    if (!n.ok()) {
      std::fprintf(stderr, "aliked_bench: %s\n", n.status().ToString().c_str());
      return std::nullopt;
    }
    return std::move(*n);
  }();
  return net.has_value() ? &*net : nullptr;
}

void BM_AlikedForward(benchmark::State& state) {
  const Aliked* net = Loaded<Aliked>(DefaultAlikedWeightsPath());
  if (net == nullptr) {
    state.SkipWithError("no ALIKED weights (tools/fetch_lightglue.sh)");
    return;
  }
  at::manual_seed(1);
  const at::Tensor image = at::rand({1, 3, state.range(1), state.range(0)});
  for (auto _ : state) {
    const AlikedMaps maps = net->Forward(image);
    benchmark::DoNotOptimize(maps.scores.data_ptr<float>());
  }
  state.counters["threads"] = at::get_num_threads();
}
BENCHMARK(BM_AlikedForward)
    ->ArgNames({"width", "height"})
    ->Args({256, 192})
    ->Args({512, 384})
    ->Unit(benchmark::kMillisecond);

void BM_AlikedDetect(benchmark::State& state) {
  const Aliked* net = Loaded<Aliked>(DefaultAlikedWeightsPath());
  if (net == nullptr) {
    state.SkipWithError("no ALIKED weights (tools/fetch_lightglue.sh)");
    return;
  }
  at::manual_seed(1);
  const at::Tensor image = at::rand({1, 3, state.range(1), state.range(0)});
  int64_t found = 0;
  for (auto _ : state) {
    StatusOr<AlikedKeypoints> k = net->Detect(image, AlikedDetectParams{});
    if (!k.ok()) {
      state.SkipWithError(k.status().ToString().c_str());
      return;
    }
    found = k->points.size(0);
    benchmark::DoNotOptimize(found);
  }
  state.counters["keypoints"] = static_cast<double>(found);
  state.counters["threads"] = at::get_num_threads();
}
BENCHMARK(BM_AlikedDetect)
    ->ArgNames({"width", "height"})
    ->Args({256, 192})
    ->Args({512, 384})
    ->Unit(benchmark::kMillisecond);

void BM_AlikedLightGlueMatch(benchmark::State& state) {
  const LightGlue* net = Loaded<LightGlue>(DefaultAlikedLightGlueWeightsPath());
  if (net == nullptr) {
    state.SkipWithError("no LightGlue weights for ALIKED (tools/fetch_lightglue.sh)");
    return;
  }
  const int64_t n = state.range(0);
  at::manual_seed(1);
  LightGlueFeatures a, b;
  a.width = b.width = 512;
  a.height = b.height = 384;
  a.points = at::rand({n, 2}) * at::tensor({500.0f, 372.0f}) + 6.0f;
  b.points = a.points - at::tensor({5.0f, 3.0f});
  const at::Tensor d = at::randn({n, Aliked::kDescriptorDim});
  const at::Tensor e = d + 0.3 * at::randn({n, Aliked::kDescriptorDim});
  a.descriptors = d / d.norm(2, {1}, /*keepdim=*/true);
  b.descriptors = e / e.norm(2, {1}, /*keepdim=*/true);
  const bool adaptive = state.range(1) != 0;
  const LightGlueParams params{0.1, adaptive ? 0.99 : -1, adaptive ? 0.95 : -1};
  LightGlueMatches last;
  for (auto _ : state) {
    StatusOr<LightGlueMatches> m = net->Match(a, b, params);
    if (!m.ok()) {
      state.SkipWithError(m.status().ToString().c_str());
      return;
    }
    last = std::move(*m);
    benchmark::DoNotOptimize(last.pairs.data());
  }
  state.counters["matches"] = static_cast<double>(last.pairs.size());
  state.counters["layers"] = last.layers_run;
  state.counters["threads"] = at::get_num_threads();
}
BENCHMARK(BM_AlikedLightGlueMatch)
    ->ArgNames({"points", "adaptive"})
    ->ArgsProduct({{512, 1024}, {1, 0}})
    ->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace noctua

BENCHMARK_MAIN();
