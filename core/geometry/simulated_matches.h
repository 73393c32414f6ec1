// Simulated stereo correspondences with a known relative pose: the geometry-only stand-in
// for a matched image pair, used by `noctua demo`, the RANSAC benchmark and tests.
//
// Scene points are drawn in the source camera's field of view at depths spread like a road
// scene's; both cameras measure (u, v, d) with Gaussian pixel noise, so depth noise grows
// with z^2 as real stereo does; a fraction of matches are replaced by gross outliers (a
// random target pixel and disparity). Points are back-projected from the noisy measurements,
// as the real pipeline back-projects from SGBM disparity.
// Thread-safety: pure function of its arguments.
#ifndef NOCTUA_CORE_GEOMETRY_SIMULATED_MATCHES_H_
#define NOCTUA_CORE_GEOMETRY_SIMULATED_MATCHES_H_

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "core/geometry/frames.h"
#include "core/geometry/stereo_camera.h"

namespace noctua {

struct SimulatedMatchOptions {
  int num_matches = 768;          // one per 16 x 16 cell at 512 x 384
  double outlier_fraction = 0.3;  // replaced by gross outliers
  double pixel_noise = 0.5;       // std of u, v and d measurement noise (pixels)
  double min_depth = 2.0, max_depth = 40.0;
  int width = 512, height = 384;
  uint64_t seed = 0;
};

struct SimulatedMatches {
  Eigen::Matrix3Xd source;  // back-projected source points
  Eigen::Matrix3Xd target;  // back-projected target points
  Eigen::VectorXd weights;  // 1, or 0 where the measured disparity is out of range
  std::vector<uint8_t> is_outlier;
};

SimulatedMatches SimulateMatches(const StereoCamera& camera, const RelativePose& T_ts,
                                 const SimulatedMatchOptions& options);

}  // namespace noctua

#endif  // NOCTUA_CORE_GEOMETRY_SIMULATED_MATCHES_H_
