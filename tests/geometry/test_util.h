// Helpers shared by the geometry tests: seeded random rotations, transforms and points.
#ifndef NOCTUA_TESTS_GEOMETRY_TEST_UTIL_H_
#define NOCTUA_TESTS_GEOMETRY_TEST_UTIL_H_

#include <random>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "core/geometry/se3.h"

namespace noctua::testing {

inline Eigen::Matrix3d RandomRotation(std::mt19937_64& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  Eigen::Quaterniond q(n(rng), n(rng), n(rng), n(rng));
  return q.normalized().toRotationMatrix();
}

inline SE3 RandomTransform(std::mt19937_64& rng, double max_translation = 5.0) {
  std::uniform_real_distribution<double> u(-max_translation, max_translation);
  return SE3(RandomRotation(rng), Eigen::Vector3d(u(rng), u(rng), u(rng)));
}

inline Eigen::Matrix3Xd RandomPoints(std::mt19937_64& rng, int n, double scale = 10.0) {
  std::uniform_real_distribution<double> u(-scale, scale);
  Eigen::Matrix3Xd p(3, n);
  for (int i = 0; i < n; ++i) p.col(i) = Eigen::Vector3d(u(rng), u(rng), u(rng));
  return p;
}

inline Eigen::Matrix3Xd Apply(const SE3& T, const Eigen::Matrix3Xd& p) {
  return (T.rotation() * p).colwise() + T.translation();
}

inline double RotationError(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return (a - b).cwiseAbs().maxCoeff();
}

}  // namespace noctua::testing

#endif  // NOCTUA_TESTS_GEOMETRY_TEST_UTIL_H_
