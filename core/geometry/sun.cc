#include "core/geometry/sun.h"

#include <algorithm>
#include <cmath>

namespace noctua {
namespace {
constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;
}  // namespace

Eigen::Vector3d SunDirection(double latitude_deg, int day_of_year, double hour_of_day) {
  const double decl = -23.44 * kDeg * std::cos(2 * kPi / 365.0 * (day_of_year + 10));
  const double H = 15.0 * kDeg * (hour_of_day - 12.0);  // hour angle, afternoon positive
  const double phi = latitude_deg * kDeg;
  return Eigen::Vector3d(
      -std::cos(decl) * std::sin(H),
      std::sin(decl) * std::cos(phi) - std::cos(decl) * std::cos(H) * std::sin(phi),
      std::sin(decl) * std::sin(phi) + std::cos(decl) * std::cos(H) * std::cos(phi));
}

void SunPosition(double latitude_deg, int day_of_year, double hour_of_day, double* elevation_deg,
                 double* azimuth_deg) {
  const Eigen::Vector3d v = SunDirection(latitude_deg, day_of_year, hour_of_day);
  *elevation_deg = std::asin(std::clamp(v.z(), -1.0, 1.0)) / kDeg;
  double az = std::atan2(v.x(), v.y()) / kDeg;
  if (az < 0) az += 360;
  *azimuth_deg = az;
}

}  // namespace noctua
