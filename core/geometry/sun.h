// Where the sun is: its direction from the latitude, the day of the year and the local solar
// hour (solar declination and hour angle; no equation of time, no refraction). The renderer
// lights its worlds with it and evaluation classes a run's darkness by it, so it sits here,
// below both (core/data/synth, core/localize).
// Thread-safety: pure functions.
#ifndef NOCTUA_CORE_GEOMETRY_SUN_H_
#define NOCTUA_CORE_GEOMETRY_SUN_H_

#include <Eigen/Core>

namespace noctua {

// Unit vector towards the sun in (east, north, up).
Eigen::Vector3d SunDirection(double latitude_deg, int day_of_year, double hour_of_day);

// Solar elevation (degrees above the horizon) and azimuth (degrees from north through east).
void SunPosition(double latitude_deg, int day_of_year, double hour_of_day, double* elevation_deg,
                 double* azimuth_deg);

}  // namespace noctua

#endif  // NOCTUA_CORE_GEOMETRY_SUN_H_
