// Data pipeline throughput at the paper's image size (512 x 384): PNG decode/encode, StereoSGBM,
// hashing, and the loader's pairs per second (per worker thread = per core) with a cold and a
// warm disparity cache.
//   build/bench/data_bench [--benchmark_filter=Loader]
#include <benchmark/benchmark.h>
#include <stdlib.h>
#include <unistd.h>

#include <cmath>
#include <ctime>
#include <filesystem>
#include <random>
#include <string>

#include "core/data/disparity.h"
#include "core/data/image_codec.h"
#include "core/data/pose_graph.h"
#include "core/data/samples.h"
#include "core/data/sha256.h"
#include "core/data/utias_layout.h"
#ifdef NOCTUA_DATA_BENCH_LOADER
#include "core/data/loader.h"
#endif

namespace noctua {
namespace {

constexpr int kW = 512, kH = 384, kFrames = 12, kRuns = 2, kShift = 9;

// Smooth structure plus sensor-like noise: compresses like a photograph, not like white noise.
Image SceneImage(int seed, int shift) {
  Image im(kW, kH, 3);
  std::mt19937 rng(seed);
  std::normal_distribution<float> noise(0.0f, 4.0f);
  for (int y = 0; y < kH; ++y) {
    for (int x = 0; x < kW; ++x) {
      const double u = x + shift;
      for (int c = 0; c < 3; ++c) {
        const double v = 120 + 50 * std::sin(0.05 * u + seed + c) * std::cos(0.031 * y - c) +
                         30 * std::sin(0.17 * u * (1 + 0.1 * c) + 0.05 * y) + noise(rng);
        im.at(x, y, c) = static_cast<uint8_t>(std::clamp(v, 0.0, 255.0));
      }
    }
  }
  return im;
}

struct BenchData {
  std::string root;
  UtiasDataset dataset;
  std::vector<Sample> samples;
  Image left, right;
  std::string png;
};

BenchData* Data() {
  static BenchData* data = [] {
    auto* d = new BenchData;
    char tmpl[] = "/tmp/noctua_data_bench_XXXXXX";
    d->root = ::mkdtemp(tmpl);
    DatasetCalibration calib;  // In-the-Dark, 512 x 384
    UtiasWriter w = *UtiasWriter::Create(d->root, calib);
    for (int run = 0; run < kRuns; ++run) {
      std::vector<PoseGraphEdge> edges;
      for (int i = 0; i < kFrames; ++i) {
        const Image l = SceneImage(run * 100 + i, 0), r = SceneImage(run * 100 + i, kShift);
        (void)w.WriteStereoPair({run, i}, l, r);
        if (run == 0 && i + 1 < kFrames) {
          edges.push_back(MakeEdge({0, i}, {0, i + 1},
                                   SE3(Eigen::Matrix3d::Identity(), Eigen::Vector3d(-1, 0, 0))));
        } else if (run != 0) {
          edges.push_back(MakeEdge({run, i}, {0, i},
                                   SE3(Eigen::Matrix3d::Identity(), Eigen::Vector3d(0, 0.3, 0))));
        }
      }
      (void)w.WriteRunFiles(run, edges);
    }
    d->dataset = *ReadUtiasDataset(d->root);
    const PoseGraph g = *PoseGraph::FromDataset(d->dataset);
    PairOptions p;
    p.query_runs = {1};
    p.train_pairs = 24;
    p.test_pairs = 0;
    d->samples = SamplePairs(d->dataset, g, p)->train;
    d->left = SceneImage(1, 0);
    d->right = SceneImage(1, kShift);
    d->png = *EncodePng(d->left);
    return d;
  }();
  return data;
}

void BM_DecodePng(benchmark::State& state) {
  const BenchData* d = Data();
  for (auto _ : state) benchmark::DoNotOptimize(DecodePng(d->png));
  state.SetItemsProcessed(state.iterations());
  state.counters["png_kB"] = d->png.size() / 1024.0;
}
BENCHMARK(BM_DecodePng)->Unit(benchmark::kMillisecond);

void BM_EncodePng(benchmark::State& state) {
  const BenchData* d = Data();
  size_t bytes = 0;
  for (auto _ : state) {
    StatusOr<std::string> png = EncodePng(d->left, static_cast<int>(state.range(0)));
    bytes = png->size();
  }
  state.SetItemsProcessed(state.iterations());
  state.counters["png_kB"] = bytes / 1024.0;
}
BENCHMARK(BM_EncodePng)->Arg(1)->Arg(3)->Arg(6)->Unit(benchmark::kMillisecond);

void BM_DecodeJpeg(benchmark::State& state) {
  const BenchData* d = Data();
  const std::string jpg = *EncodeJpeg(d->left, 95);
  for (auto _ : state) benchmark::DoNotOptimize(DecodeJpeg(jpg));
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_DecodeJpeg)->Unit(benchmark::kMillisecond);

void BM_Sgbm(benchmark::State& state) {
  const BenchData* d = Data();
  for (auto _ : state) benchmark::DoNotOptimize(ComputeDisparity(d->left, d->right, SgbmOptions{}));
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_Sgbm)->Unit(benchmark::kMillisecond);

void BM_CacheKey(benchmark::State& state) {
  const BenchData* d = Data();
  const DisparityCache cache = *DisparityCache::Open("", SgbmOptions{});
  for (auto _ : state) benchmark::DoNotOptimize(cache.Key(d->left, d->right));
  state.SetBytesProcessed(state.iterations() * 2 * d->left.size_bytes());
}
BENCHMARK(BM_CacheKey)->Unit(benchmark::kMillisecond);

#ifdef NOCTUA_DATA_BENCH_LOADER
// One epoch of 24 pairs per iteration. Arg 0: workers; arg 1: 1 = warm disparity cache.
void BM_Loader(benchmark::State& state) {
  const BenchData* d = Data();
  LoaderOptions o;
  o.batch_size = 2;
  o.workers = static_cast<int>(state.range(0));
  o.prefetch_batches = 2 * o.workers;
  const bool cached = state.range(1) != 0;
  std::string cache_dir;
  if (cached) {
    cache_dir = d->root + "/cache_" + std::to_string(o.workers);
    o.disparity_cache = cache_dir;
  }
  auto loader = *PairLoader::Create(d->dataset, d->samples, o, SgbmOptions{});
  auto epoch = [&](int64_t e) {
    loader->StartEpoch(e);
    while (true) {
      StatusOr<std::optional<PairBatch>> b = loader->Next();
      if (!b.ok() || !b->has_value()) break;
      benchmark::DoNotOptimize(b->value().source_left.data_ptr());
    }
  };
  if (cached) epoch(0);  // fill the cache
  int64_t e = 1;
  // Process CPU time over all threads: pairs per CPU-second is the per-core rate even on a
  // machine that other work shares.
  const std::clock_t cpu_start = std::clock();
  for (auto _ : state) epoch(e++);
  const double cpu_seconds = double(std::clock() - cpu_start) / CLOCKS_PER_SEC;
  const double pairs = static_cast<double>(state.iterations()) * d->samples.size();
  state.SetItemsProcessed(static_cast<int64_t>(pairs));
  state.counters["pairs_per_s_per_worker"] =
      benchmark::Counter(pairs / o.workers, benchmark::Counter::kIsRate);
  state.counters["pairs_per_cpu_s"] = pairs / cpu_seconds;
}
BENCHMARK(BM_Loader)
    ->ArgsProduct({{1, 2}, {0, 1}})
    ->ArgNames({"workers", "cached"})
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond);
#endif

void RemoveBenchData() {
  std::error_code ec;
  std::filesystem::remove_all(Data()->root, ec);
}

}  // namespace
}  // namespace noctua

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  noctua::RemoveBenchData();
  return 0;
}
