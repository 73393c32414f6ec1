// RANSAC cost per image pair at the paper's 768 matches, public settings against Noctua's,
// across outlier rates. Run: build/bench/ransac_bench
#include <benchmark/benchmark.h>

#include "core/geometry/frames.h"
#include "core/geometry/ransac.h"
#include "core/geometry/simulated_matches.h"

namespace noctua {
namespace {

RansacOptions Public() {
  RansacOptions o;
  o.adaptive = false;
  o.local_refinement = false;
  o.refit_rounds = 1;
  o.inlier_metric = "euclidean";
  return o;
}

void BM_Ransac(benchmark::State& state, bool noctua_defaults) {
  const double outliers = static_cast<double>(state.range(0)) / 100.0;
  const StereoCamera camera = *StereoCamera::Create(StereoCalibration{});
  const CameraMounting mount = CameraMounting::InTheDark();
  const RelativePose T = mount.ToCamera(VehicleRelativePose(
      SE3(RotationFromRollPitchYaw(0, 0, 0.03), Eigen::Vector3d(0.5, -0.4, 0))));
  SimulatedMatchOptions sim;
  sim.outlier_fraction = outliers;
  std::vector<SimulatedMatches> problems;
  for (uint64_t s = 0; s < 16; ++s) {
    sim.seed = s;
    problems.push_back(SimulateMatches(camera, T, sim));
  }
  RansacOptions opt = noctua_defaults ? RansacOptions{} : Public();
  size_t i = 0;
  int64_t iterations = 0;
  for (auto _ : state) {
    const SimulatedMatches& m = problems[i++ % problems.size()];
    StatusOr<RansacResult> r = RunRansac(m.source, m.target, m.weights, opt, &camera.calibration());
    iterations += r->iterations;
    benchmark::DoNotOptimize(r);
  }
  state.counters["hypotheses"] =
      benchmark::Counter(static_cast<double>(iterations) / static_cast<double>(state.iterations()));
}

BENCHMARK_CAPTURE(BM_Ransac, public_15_iterations, false)->Arg(30)->Arg(50)->Arg(70)
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_Ransac, noctua, true)->Arg(30)->Arg(50)->Arg(70)
    ->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace noctua

BENCHMARK_MAIN();
