// The frame conventions of Noctua, written once, in the types (docs/conventions.md).
//
// - Source = the day (map, teach) stereo pair; target = the night (live, repeat) pair.
// - Cameras: left-camera frame, x right, y down, z forward. Vehicle: x forward, y left, z up.
// - Transform<To, From> maps point coordinates from frame From to frame To:
//   p_to = T * p_from. The label of a sample and the result of localization is
//   RelativePose = Transform<TargetCamera, SourceCamera> (T_ts: p_t = T_ts p_s).
// - The camera mounting T_sv maps vehicle points into the sensor frame (p_s = T_sv p_v);
//   the same mounting holds on the map and the live run, so the vehicle-frame relative pose is
//   T_v = T_sv^-1 T_ts T_sv.
// Composition only type-checks when the frames chain: Transform<A, B> * Transform<B, C>.
// Thread-safety: value types.
#ifndef NOCTUA_CORE_GEOMETRY_FRAMES_H_
#define NOCTUA_CORE_GEOMETRY_FRAMES_H_

#include "core/geometry/se3.h"

namespace noctua {

// Frame tags.
struct SourceCamera {};
struct TargetCamera {};
struct SourceVehicle {};
struct TargetVehicle {};

template <typename To, typename From>
class Transform {
 public:
  Transform() = default;
  explicit Transform(const SE3& T) : T_(T) {}

  const SE3& se3() const { return T_; }
  Eigen::Vector3d Apply(const Eigen::Vector3d& p_from) const { return T_ * p_from; }
  Transform<From, To> Inverse() const { return Transform<From, To>(T_.Inverse()); }

  template <typename Mid>
  friend Transform<To, Mid> operator*(const Transform<To, From>& a,
                                      const Transform<From, Mid>& b) {
    return Transform<To, Mid>(a.T_ * b.se3());
  }

 private:
  SE3 T_;
};

using RelativePose = Transform<TargetCamera, SourceCamera>;          // T_ts
using VehicleRelativePose = Transform<TargetVehicle, SourceVehicle>;  // T_sv^-1 T_ts T_sv

// The UTIAS In-the-Dark mounting (docs/conventions.md, Frames and poses), row-major: about
// 1.5 m up, looking forward and about 19 degrees down.
inline constexpr double kInTheDarkTsvRowMajor[16] = {
    0.000796327, -1,           0,         0.119873,  //
    -0.330472,   -0.000263164, -0.943816, 1.49473,   //
    0.943815,    0.000751586,  -0.330472, 0.354804,  //
    0,           0,            0,         1};

// The camera mounting: converts relative poses between camera and vehicle frames.
class CameraMounting {
 public:
  // T_sv: maps vehicle-frame points into the left-camera frame.
  explicit CameraMounting(const SE3& T_sv) : T_sv_(T_sv) {}
  // The In-the-Dark mounting, re-orthonormalised.
  static CameraMounting InTheDark();

  const SE3& T_sv() const { return T_sv_; }

  VehicleRelativePose ToVehicle(const RelativePose& T_ts) const {
    return VehicleRelativePose(T_sv_.Inverse() * T_ts.se3() * T_sv_);
  }
  RelativePose ToCamera(const VehicleRelativePose& T_v) const {
    return RelativePose(T_sv_ * T_v.se3() * T_sv_.Inverse());
  }

 private:
  SE3 T_sv_;
};

}  // namespace noctua

#endif  // NOCTUA_CORE_GEOMETRY_FRAMES_H_
