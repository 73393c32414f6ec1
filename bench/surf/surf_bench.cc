// Cost of the classical rows (SURF written here, SIFT and ORB from OpenCV) per image and per
// localized pair, and of the dense SURF loss (forward + backward) of TransNet + SURF, at 128 x 96
// and 512 x 384 on a ray-traced room with known pose (tests/surf/synthetic_scene.h).
// Run: MALLOC_MMAP_MAX_=0 MALLOC_TRIM_THRESHOLD_=68719476736 build/bench/surf_bench
#include <benchmark/benchmark.h>

#include <map>
#include <memory>

#include "core/features/classical_localizer.h"
#include "tests/surf/synthetic_scene.h"

#ifdef NOCTUA_SURF_BENCH_TORCH
#include <ATen/ATen.h>

#include "core/features/dense_surf_torch.h"
#endif

namespace noctua {
namespace {

constexpr double kPi = 3.14159265358979323846;

struct Pair {
  StereoCamera camera;
  SE3 truth;
  testing::RenderedStereo source, target;
};

// 128 x 96: the tests' rig; 512 x 384: the In-the-Dark calibration. Rendered once per size.
const Pair& GetPair(int width) {
  static std::map<int, std::unique_ptr<Pair>> cache;
  std::unique_ptr<Pair>& p = cache[width];
  if (!p) {
    const StereoCalibration calib = width == 128 ? testing::TestCalibration() : StereoCalibration{};
    const StereoCamera camera = *StereoCamera::Create(calib);
    const Eigen::Matrix3d R_st = RotationFromRollPitchYaw(0.0, 3.0 * kPi / 180, 0.0);
    const Eigen::Vector3d centre(0.1, 0.0, 0.3);
    const SE3 truth(R_st.transpose(), -(R_st.transpose() * centre));
    const auto scene = testing::RoomScene();
    const int height = width * 3 / 4;
    p = std::make_unique<Pair>(Pair{camera, truth,
                                    testing::RenderStereo(scene, camera, width, height, SE3()),
                                    testing::RenderStereo(scene, camera, width, height, truth)});
  }
  return *p;
}

ClassicalOptions Options(int width) {
  ClassicalOptions o;
  if (width == 128) o.sgbm.num_disparities = 32;  // the small rig has disparities < 20
  return o;
}

void BM_Extract(benchmark::State& state, ClassicalMethod method) {
  const int width = static_cast<int>(state.range(0));
  const Pair& pair = GetPair(width);
  const ClassicalOptions options = Options(width);
  size_t keypoints = 0;
  for (auto _ : state) {
    StatusOr<ClassicalFeatures> f = ExtractClassicalFeatures(pair.source.left, method, options);
    keypoints = f->size();
    benchmark::DoNotOptimize(f);
  }
  state.counters["keypoints"] = static_cast<double>(keypoints);
}

void BM_Localize(benchmark::State& state, ClassicalMethod method) {
  const int width = static_cast<int>(state.range(0));
  const Pair& pair = GetPair(width);
  const ClassicalOptions options = Options(width);
  RansacOptions ransac;
  ransac.inlier_threshold = static_cast<double>(state.range(1)) / 100.0;
  ClassicalLocalization last;
  for (auto _ : state) {
    StatusOr<ClassicalLocalization> r = LocalizeClassical(
        {pair.source.left, pair.source.right, cv::Mat()},
        {pair.target.left, pair.target.right, cv::Mat()}, pair.camera, method, options, ransac);
    last = *r;
    benchmark::DoNotOptimize(last);
  }
  state.counters["matches"] = last.candidates;
  state.counters["inliers"] = last.inliers;
  state.counters["err_t_cm"] =
      100 * SE3::TranslationDistance(last.T_target_source.se3(), pair.truth);
  state.counters["err_R_deg"] =
      SE3::RotationAngle(last.T_target_source.se3(), pair.truth) * 180 / kPi;
}

#define CLASSICAL_BENCH(name, method)                                                             \
  BENCHMARK_CAPTURE(BM_Extract, name, method)->Arg(128)->Arg(512)->Unit(benchmark::kMillisecond); \
  BENCHMARK_CAPTURE(BM_Localize, name, method)                                                    \
      ->Args({128, 25})                                                                           \
      ->Args({512, 25})                                                                           \
      ->Args({512, 400})                                                                          \
      ->Unit(benchmark::kMillisecond);
CLASSICAL_BENCH(surf, ClassicalMethod::kSurf)
CLASSICAL_BENCH(sift, ClassicalMethod::kSift)
CLASSICAL_BENCH(orb, ClassicalMethod::kOrb)

#ifdef NOCTUA_SURF_BENCH_TORCH
// One training-step's worth of the TransNet + SURF loss: maps of the transformed night image
// (with gradient) and of the day image, L1, backward. Batch 2, RGB.
void BM_DenseSurfLoss(benchmark::State& state) {
  const int64_t width = state.range(0);
  const int64_t height = width * 3 / 4;
  at::manual_seed(0);
  const at::Tensor day = at::rand({2, 3, height, width});
  const at::Tensor night = at::rand({2, 3, height, width});
  const DenseSurfOptions options;
  for (auto _ : state) {
    at::Tensor x = night.clone().requires_grad_(true);
    StatusOr<DenseSurfLoss> loss = DenseSurfL1Loss(x, day, options);
    loss->total.backward();
    benchmark::DoNotOptimize(x.grad().data_ptr());
  }
}
BENCHMARK(BM_DenseSurfLoss)->Arg(128)->Arg(512)->Unit(benchmark::kMillisecond);
#endif

}  // namespace
}  // namespace noctua

BENCHMARK_MAIN();
