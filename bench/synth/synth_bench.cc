// Renders per second per core: one thread renders whole stereo frames (both cameras, sensor
// model, as `noctua synth` does per task), at 128 x 96, 256 x 192 and 512 x 384, by day and
// at night (night adds lamp and headlight shadow rays). Counters: stereo frames/s and
// megapixels/s on one core (the dataset renderer scales over cores one frame per task), plus
// the PNG + PFM encoding a written frame costs.
//   build-*/bench/synth_bench --benchmark_min_time=2
#include <benchmark/benchmark.h>

#include <memory>

#include "core/data/image_codec.h"
#include "core/data/synth/synthesizer.h"

namespace noctua::synth {
namespace {

const Synthesizer& World(int width, int height) {
  static std::unique_ptr<Synthesizer> cache[3];
  const int slot = width == 128 ? 0 : (width == 256 ? 1 : 2);
  if (!cache[slot]) {
    SynthOptions o;
    o.runs = 2;
    o.frames = 200;
    o.width = width;
    o.height = height;
    o.seed = 5;
    o.schedule.first_repeat_hour = 24.0;  // run 1 at midnight
    StatusOr<std::unique_ptr<Synthesizer>> s = Synthesizer::Create(o, CameraOptions());
    if (!s.ok()) std::abort();
    cache[slot] = std::move(s).value();
  }
  return *cache[slot];
}

void BM_RenderStereoFrame(benchmark::State& state) {
  const int w = static_cast<int>(state.range(0)), h = w * 3 / 4;
  const int run = static_cast<int>(state.range(1));  // 0: day, 1: night
  const Synthesizer& s = World(w, h);
  int frame = 0;
  for (auto _ : state) {
    StereoFrame f = s.RenderFrame(run, frame, 1);
    benchmark::DoNotOptimize(f.left.data());
    frame = (frame + 7) % 200;
  }
  state.counters["frames/s/core"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.counters["Mpx/s/core"] = benchmark::Counter(
      static_cast<double>(state.iterations()) * 2.0 * w * h / 1e6, benchmark::Counter::kIsRate);
  state.SetLabel(run == 0 ? "day" : "night");
}
BENCHMARK(BM_RenderStereoFrame)
    ->Args({128, 0})
    ->Args({128, 1})
    ->Args({256, 0})
    ->Args({256, 1})
    ->Args({512, 0})
    ->Args({512, 1})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

void BM_EncodeFrame(benchmark::State& state) {
  const Synthesizer& s = World(512, 384);
  const StereoFrame f = s.RenderFrame(0, 10, 1);
  for (auto _ : state) {
    StatusOr<std::string> a = EncodePng(f.left, 3), b = EncodePng(f.right, 3);
    std::string c = EncodePfm(f.depth_left), d = EncodePfm(f.depth_right);
    benchmark::DoNotOptimize(a.ok() && b.ok());
    benchmark::DoNotOptimize(c.data());
    benchmark::DoNotOptimize(d.data());
  }
  state.counters["frames/s/core"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_EncodeFrame)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace noctua::synth

BENCHMARK_MAIN();
