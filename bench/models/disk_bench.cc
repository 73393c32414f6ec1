// Cost of the pretrained DISK row's two networks (tools/fetch_lightglue.sh): DISK's detection
// (core/models/disk.h: the U-Net, the window maxima, 1024 keypoints) per image size, and one
// match by the LightGlue for DISK (core/models/lightglue.h) per point count, with the
// package's defaults (point pruning and early stopping) and with both off. The image is
// seeded noise; the features are two views of one random point set (the second shifted by a
// few pixels, its descriptors perturbed), as in lightglue_bench.cc.
// bench/reference/disk_lightglue_latency.py times the package's own code on the same inputs.
// Run: MALLOC_MMAP_MAX_=0 MALLOC_TRIM_THRESHOLD_=68719476736 build/bench/disk_bench
#include <benchmark/benchmark.h>

#include <cstdio>
#include <optional>
#include <string>

#include <ATen/ATen.h>
#include <ATen/Parallel.h>

#include "core/models/disk.h"
#include "core/models/lightglue.h"

namespace noctua {
namespace {

template <typename Net>
const Net* Loaded(const std::string& path) {
  static const std::optional<Net> net = [&]() -> std::optional<Net> {
    StatusOr<Net> n = Net::Load(path, at::kCPU);
    if (!n.ok()) {
      std::fprintf(stderr, "disk_bench: %s\n", n.status().ToString().c_str());
      return std::nullopt;
    }
    return std::move(*n);
  }();
  return net.has_value() ? &*net : nullptr;
}

void BM_DiskDetect(benchmark::State& state) {
  const Disk* net = Loaded<Disk>(DefaultDiskWeightsPath());
  if (net == nullptr) {
    state.SkipWithError("no DISK weights (tools/fetch_lightglue.sh)");
    return;
  }
  at::manual_seed(1);
  const at::Tensor image = at::rand({1, 3, state.range(1), state.range(0)});
  int64_t found = 0;
  for (auto _ : state) {
    StatusOr<DiskKeypoints> k = net->Detect(image, DiskDetectParams{});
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
BENCHMARK(BM_DiskDetect)
    ->ArgNames({"width", "height"})
    ->Args({256, 192})
    ->Args({512, 384})
    ->Unit(benchmark::kMillisecond);

void BM_DiskLightGlueMatch(benchmark::State& state) {
  const LightGlue* net = Loaded<LightGlue>(DefaultDiskLightGlueWeightsPath());
  if (net == nullptr) {
    state.SkipWithError("no LightGlue weights for DISK (tools/fetch_lightglue.sh)");
    return;
  }
  const int64_t n = state.range(0);
  at::manual_seed(1);
  LightGlueFeatures a, b;
  a.width = b.width = 512;
  a.height = b.height = 384;
  a.points = at::rand({n, 2}) * at::tensor({500.0f, 372.0f}) + 6.0f;
  b.points = a.points - at::tensor({5.0f, 3.0f});
  const at::Tensor d = at::randn({n, Disk::kDescriptorDim});
  const at::Tensor e = d + 0.3 * at::randn({n, Disk::kDescriptorDim});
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
BENCHMARK(BM_DiskLightGlueMatch)
    ->ArgNames({"points", "adaptive"})
    ->ArgsProduct({{512, 1024, 2048}, {1, 0}})
    ->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace noctua

BENCHMARK_MAIN();
