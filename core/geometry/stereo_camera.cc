#include "core/geometry/stereo_camera.h"

#include <cmath>

#include <fmt/format.h>

namespace noctua {
namespace {

Status CheckPositive(const char* field, double value) {
  if (!std::isfinite(value) || value <= 0.0) {
    return InvalidArgumentError(
        fmt::format("calibration.{}: must be finite and > 0 (got {})", field, value));
  }
  return Status::Ok();
}

Status CheckNonNegative(const char* field, double value) {
  if (!std::isfinite(value) || value < 0.0) {
    return InvalidArgumentError(
        fmt::format("calibration.{}: must be finite and >= 0 (got {})", field, value));
  }
  return Status::Ok();
}

}  // namespace

Status StereoCalibration::Validate() const {
  NOCTUA_RETURN_IF_ERROR(CheckPositive("fu", fu));
  NOCTUA_RETURN_IF_ERROR(CheckPositive("fv", fv));
  NOCTUA_RETURN_IF_ERROR(CheckNonNegative("cu", cu));
  NOCTUA_RETURN_IF_ERROR(CheckNonNegative("cv", cv));
  NOCTUA_RETURN_IF_ERROR(CheckPositive("baseline", baseline));
  return Status::Ok();
}

StereoCalibration StereoCalibration::Scaled(double sx, double sy) const {
  StereoCalibration c = *this;
  c.fu = fu * sx;
  c.fv = fv * sy;
  c.cu = (cu + 0.5) * sx - 0.5;
  c.cv = (cv + 0.5) * sy - 0.5;
  return c;
}

void StereoCalibration::VisitFields(FieldVisitor& v) {
  v.Field("fu", fu, "horizontal focal length (pixels)");
  v.Field("fv", fv, "vertical focal length (pixels)");
  v.Field("cu", cu, "principal point u (pixels, 0 = centre of the first pixel)");
  v.Field("cv", cv, "principal point v (pixels)");
  v.Field("baseline", baseline, "stereo baseline (metres)");
}

StatusOr<StereoCamera> StereoCamera::Create(const StereoCalibration& calibration,
                                            double min_depth, double max_depth) {
  NOCTUA_RETURN_IF_ERROR(calibration.Validate());
  if (!std::isfinite(min_depth) || min_depth <= 0.0) {
    return InvalidArgumentError(
        fmt::format("camera.min_depth: must be finite and > 0 (got {})", min_depth));
  }
  if (!std::isfinite(max_depth) || max_depth <= min_depth) {
    return InvalidArgumentError(fmt::format(
        "camera.max_depth: must be finite and > min_depth = {} (got {})", min_depth, max_depth));
  }
  return StereoCamera(calibration, min_depth, max_depth);
}

Eigen::Vector3d StereoCamera::Project(const Eigen::Vector3d& p) const {
  const double inv_z = 1.0 / p.z();
  return {calib_.fu * p.x() * inv_z + calib_.cu, calib_.fv * p.y() * inv_z + calib_.cv,
          calib_.fu * calib_.baseline * inv_z};
}

Eigen::Vector3d StereoCamera::BackProject(double u, double v, double d) const {
  const double s = calib_.baseline / d;
  return {s * (u - calib_.cu), s * (calib_.fu / calib_.fv) * (v - calib_.cv), s * calib_.fu};
}

bool StereoCamera::IsValidDisparity(double d) const {
  return std::isfinite(d) && d >= min_disparity() && d <= max_disparity();
}

bool StereoCamera::IsValidDepth(double z) const {
  return std::isfinite(z) && z >= min_depth_ && z <= max_depth_;
}

}  // namespace noctua
