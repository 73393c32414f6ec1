#include "core/geometry/camera_options.h"

#include <array>

#include <fmt/format.h>

namespace noctua {

Status CameraOptions::Validate() const {
  NOCTUA_RETURN_IF_ERROR(Camera().status());
  return Mounting().status();
}

StatusOr<StereoCamera> CameraOptions::Camera() const {
  return StereoCamera::Create(calibration, min_depth, max_depth);
}

StatusOr<CameraMounting> CameraOptions::Mounting() const {
  if (T_sv.size() != 16) {
    return InvalidArgumentError(
        fmt::format("camera.T_sv: expected 16 numbers (row-major 4 x 4), got {}", T_sv.size()));
  }
  std::array<double, 16> m{};
  std::copy(T_sv.begin(), T_sv.end(), m.begin());
  StatusOr<SE3> T = SE3::FromRowMajor(m, 1e-4);
  if (!T.ok()) return T.status().WithContext("camera.T_sv");
  return CameraMounting(*T);
}

void CameraOptions::VisitFields(FieldVisitor& v) {
  v.Nested("calibration", calibration, "rectified stereo intrinsics");
  v.Field("min_depth", min_depth, "nearest usable depth (m)");
  v.Field("max_depth", max_depth, "farthest usable depth (m)");
  v.Field("T_sv", T_sv, "vehicle-to-camera transform, row-major 4 x 4 (p_s = T_sv p_v)");
}

}  // namespace noctua
