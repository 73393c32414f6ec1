#include "client/demo_command.h"

#include <cmath>
#include <cstdio>
#include <memory>
#include <random>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "core/geometry/path_errors.h"
#include "core/geometry/ransac.h"
#include "core/geometry/simulated_matches.h"

namespace noctua {
namespace {

struct DemoFlags {
  int pairs = 200;
  int matches = 768;
  double pixel_noise = 0.5;
  std::vector<double> outlier_fractions = {0.3, 0.5, 0.7};
  int64_t seed = 1;
};

RansacOptions PublicRansac(const RansacOptions& base) {
  RansacOptions o = base;
  o.iterations = 15;
  o.sample_size = 6;
  o.inlier_threshold = 4.0;
  o.early_exit_ratio = 0.6;
  o.adaptive = false;
  o.local_refinement = false;
  o.refit_rounds = 1;
  return o;
}

void PrintRow(const std::string& name, double outliers, const PathErrorSummary& s) {
  std::printf("%-22s %8.0f%% %9.4f %9.4f %10.3f %9.1f %8.1f%% %7lld\n", name.c_str(),
              100 * outliers, s.rms_dx, s.rms_dy, s.rms_dtheta_deg, s.mean_inliers,
              100 * s.success_rate, static_cast<long long>(s.failed));
}

int RunDemo(const CommonFlags& common, const DemoFlags& flags) {
  StatusOr<NoctuaConfig> config = SetUpProcess(common, "noctua");
  if (!config.ok()) return ReportFatal("noctua demo", config.status());
  StatusOr<StereoCamera> camera = config->camera.Camera();
  StatusOr<CameraMounting> mounting = config->camera.Mounting();
  if (!camera.ok()) return ReportFatal("noctua demo", camera.status());
  if (!mounting.ok()) return ReportFatal("noctua demo", mounting.status());
  if (flags.pairs < 1 || flags.matches < 10) {
    return ReportFatal("noctua demo", InvalidArgumentError("--pairs >= 1 and --matches >= 10"));
  }

  spdlog::info("demo: {} simulated pairs x {} matches, pixel noise {} px, seed {}", flags.pairs,
               flags.matches, flags.pixel_noise, flags.seed);
  std::printf("\nRelative pose from simulated stereo matches (In-the-Dark camera, %d pairs)\n",
              flags.pairs);
  std::printf("%-22s %9s %9s %9s %10s %9s %9s %7s\n", "RANSAC", "outliers", "dx (m)", "dy (m)",
              "dth (deg)", "inliers", "success", "failed");
  const std::vector<std::pair<std::string, RansacOptions>> variants = {
      {"public (15 it.)", PublicRansac(config->ransac)}, {"noctua", config->ransac}};
  for (double outliers : flags.outlier_fractions) {
    for (const auto& [name, options] : variants) {
      std::mt19937_64 rng(static_cast<uint64_t>(flags.seed));
      std::uniform_real_distribution<double> uni(-1.0, 1.0);
      PathErrorAccumulator acc;
      for (int i = 0; i < flags.pairs; ++i) {
        // A repeat run's offset from the taught path: along-track, lateral, heading.
        // Each draw named, so that every compiler draws them in this order.
        const double dx = 1.0 * uni(rng), dy = 1.0 * uni(rng), yaw = 3.0 * M_PI / 180 * uni(rng);
        const double roll = 0.01 * uni(rng), pitch = 0.01 * uni(rng), dz = 0.05 * uni(rng);
        const VehicleRelativePose T_v(
            SE3(RotationFromRollPitchYaw(roll, pitch, yaw), Eigen::Vector3d(dx, dy, dz)));
        const RelativePose T_ts = mounting->ToCamera(T_v);
        SimulatedMatchOptions sim;
        sim.num_matches = flags.matches;
        sim.outlier_fraction = outliers;
        sim.pixel_noise = flags.pixel_noise;
        sim.seed = rng();
        const SimulatedMatches m = SimulateMatches(*camera, T_ts, sim);
        RansacOptions o = options;
        o.seed = static_cast<int64_t>(rng() >> 1);
        StatusOr<RansacResult> r = RunRansac(m.source, m.target, m.weights, o, &camera->calibration());
        if (!r.ok()) return ReportFatal("noctua demo", r.status());
        if (!r->ok()) {
          acc.AddFailure(r->num_inliers);
          continue;
        }
        acc.AddLocalized(ComputePathError(mounting->ToVehicle(RelativePose(r->T)), T_v),
                         r->num_inliers);
      }
      PrintRow(name, outliers, acc.Summary());
    }
  }
  std::printf("\nErrors are RMS over localized pairs of log(T_est_v^-1 T_gt_v); success: "
              "within 0.25 m and 2 deg.\n");
  return 0;
}

}  // namespace

void AddDemoCommand(CLI::App* app, const CommonFlags* common, std::function<int()>* run) {
  auto flags = std::make_shared<DemoFlags>();
  CLI::App* cmd = app->add_subcommand(
      "demo", "Run the end-to-end demo on the built-in default (simulated stereo matches)");
  cmd->add_option("--pairs", flags->pairs, "Simulated image pairs per setting")
      ->capture_default_str();
  cmd->add_option("--matches", flags->matches, "Matches per pair")->capture_default_str();
  cmd->add_option("--pixel-noise", flags->pixel_noise, "Measurement noise std (pixels)")
      ->capture_default_str();
  cmd->add_option("--outliers", flags->outlier_fractions, "Outlier fractions to run")
      ->capture_default_str();
  cmd->add_option("--seed", flags->seed, "Random seed")->capture_default_str();
  cmd->callback([common, flags, run] { *run = [common, flags] { return RunDemo(*common, *flags); }; });
}

}  // namespace noctua
