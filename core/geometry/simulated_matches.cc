#include "core/geometry/simulated_matches.h"

#include <random>

namespace noctua {

SimulatedMatches SimulateMatches(const StereoCamera& camera, const RelativePose& T_ts,
                                 const SimulatedMatchOptions& o) {
  std::mt19937_64 rng(o.seed);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  std::normal_distribution<double> noise(0.0, o.pixel_noise);
  const auto& c = camera.calibration();
  SimulatedMatches m;
  m.source.resize(3, o.num_matches);
  m.target.resize(3, o.num_matches);
  m.weights.resize(o.num_matches);
  m.is_outlier.assign(static_cast<size_t>(o.num_matches), 0);

  for (int i = 0; i < o.num_matches; ++i) {
    // Find a scene point seen by both cameras: a source pixel and an inverse-depth-uniform
    // depth (near points are denser, as on a road), kept if the target sees it too.
    Eigen::Vector3d p_s, p_t, uvd_t;
    for (int attempt = 0; attempt < 1000; ++attempt) {
      const double u = uni(rng) * (o.width - 1), v = uni(rng) * (o.height - 1);
      const double inv_z = 1.0 / o.max_depth + uni(rng) * (1.0 / o.min_depth - 1.0 / o.max_depth);
      const double z = 1.0 / inv_z;
      p_s = camera.BackProject(u, v, c.fu * c.baseline / z);
      p_t = T_ts.Apply(p_s);
      if (p_t.z() <= 0.5) continue;
      uvd_t = camera.Project(p_t);
      if (uvd_t.x() >= 0 && uvd_t.x() <= o.width - 1 && uvd_t.y() >= 0 &&
          uvd_t.y() <= o.height - 1)
        break;
    }
    Eigen::Vector3d uvd_s = camera.Project(p_s);
    const bool outlier = uni(rng) < o.outlier_fraction;
    if (outlier) {
      m.is_outlier[static_cast<size_t>(i)] = 1;
      const double z = o.min_depth + uni(rng) * (o.max_depth - o.min_depth);
      uvd_t = {uni(rng) * (o.width - 1), uni(rng) * (o.height - 1), c.fu * c.baseline / z};
    }
    for (int k = 0; k < 3; ++k) {
      uvd_s(k) += noise(rng);
      uvd_t(k) += noise(rng);
    }
    const bool valid = camera.IsValidDisparity(uvd_s.z()) && camera.IsValidDisparity(uvd_t.z());
    m.weights(i) = valid ? 1.0 : 0.0;
    m.source.col(i) = valid ? camera.BackProject(uvd_s) : Eigen::Vector3d::Zero();
    m.target.col(i) = valid ? camera.BackProject(uvd_t) : Eigen::Vector3d::Zero();
  }
  return m;
}

}  // namespace noctua
