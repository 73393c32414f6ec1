// The rectified stereo camera model of the paper (eq. stereo_model / inverse_model):
//   project:      u = fu x / z + cu,  v = fv y / z + cv,  d = fu b / z
//   back-project: x = b (u - cu) / d, y = b (fu / fv) (v - cv) / d, z = fu b / d
// in the left-camera frame (x right, y down, z forward), pixels with (0, 0) at the centre of
// the top-left pixel, disparity d = uL - uR > 0.
// Thread-safety: value types; all methods are const and pure.
#ifndef NOCTUA_CORE_GEOMETRY_STEREO_CAMERA_H_
#define NOCTUA_CORE_GEOMETRY_STEREO_CAMERA_H_

#include <Eigen/Core>

#include "core/util/fields.h"
#include "core/util/status.h"

namespace noctua {

// Intrinsics of a rectified stereo pair. Defaults: UTIAS In-the-Dark (Bumblebee XB3) at
// 512 x 384.
struct StereoCalibration {
  double fu = 387.777;         // horizontal focal length, pixels
  double fv = 387.777;         // vertical focal length, pixels
  double cu = 257.446;         // principal point, pixels
  double cv = 197.718;         // principal point, pixels
  double baseline = 0.239965;  // metres

  // INVALID_ARGUMENT naming the field when a value is non-finite, a focal length or the
  // baseline is not > 0, or a principal point is negative.
  Status Validate() const;

  // The calibration of the same camera with images resized by sx horizontally and sy
  // vertically (pixel centres map as u' = (u + 0.5) sx - 0.5). The baseline is unchanged.
  StereoCalibration Scaled(double sx, double sy) const;

  void VisitFields(FieldVisitor& v);
};

// A calibration with the depth range in which a point is usable.
class StereoCamera {
 public:
  // Validates everything; INVALID_ARGUMENT naming the field otherwise.
  static StatusOr<StereoCamera> Create(const StereoCalibration& calibration,
                                       double min_depth = 0.1, double max_depth = 400.0);

  const StereoCalibration& calibration() const { return calib_; }
  double min_depth() const { return min_depth_; }
  double max_depth() const { return max_depth_; }
  // The disparity range equivalent to the depth range: [fu b / max_depth, fu b / min_depth].
  double min_disparity() const { return calib_.fu * calib_.baseline / max_depth_; }
  double max_disparity() const { return calib_.fu * calib_.baseline / min_depth_; }

  // (u, v, d) of a point in front of the camera (z > 0; for z <= 0 the result is not finite
  // or negative d, and IsValidDisparity rejects it).
  Eigen::Vector3d Project(const Eigen::Vector3d& p) const;
  // The point seen at pixel (u, v) with disparity d. Meaningful only for valid d.
  Eigen::Vector3d BackProject(double u, double v, double d) const;
  Eigen::Vector3d BackProject(const Eigen::Vector3d& uvd) const {
    return BackProject(uvd.x(), uvd.y(), uvd.z());
  }

  bool IsValidDisparity(double d) const;  // finite and within [min, max] disparity
  bool IsValidDepth(double z) const;      // finite and within [min_depth, max_depth]

 private:
  StereoCamera(const StereoCalibration& c, double min_depth, double max_depth)
      : calib_(c), min_depth_(min_depth), max_depth_(max_depth) {}
  StereoCalibration calib_;
  double min_depth_;
  double max_depth_;
};

}  // namespace noctua

#endif  // NOCTUA_CORE_GEOMETRY_STEREO_CAMERA_H_
