// The "camera" config section: intrinsics, usable depth range and the camera mounting.
#ifndef NOCTUA_CORE_GEOMETRY_CAMERA_OPTIONS_H_
#define NOCTUA_CORE_GEOMETRY_CAMERA_OPTIONS_H_

#include <vector>

#include "core/geometry/frames.h"
#include "core/geometry/stereo_camera.h"
#include "core/util/fields.h"
#include "core/util/status.h"

namespace noctua {

struct CameraOptions {
  StereoCalibration calibration;  // In-the-Dark at 512 x 384 by default
  double min_depth = 0.1;         // metres
  double max_depth = 400.0;       // metres
  std::vector<double> T_sv = std::vector<double>(std::begin(kInTheDarkTsvRowMajor),
                                                 std::end(kInTheDarkTsvRowMajor));

  Status Validate() const;
  StatusOr<StereoCamera> Camera() const;
  StatusOr<CameraMounting> Mounting() const;
  void VisitFields(FieldVisitor& v);
};

}  // namespace noctua

#endif  // NOCTUA_CORE_GEOMETRY_CAMERA_OPTIONS_H_
