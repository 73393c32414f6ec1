// Conversions between proto messages of noctua/v1/common.proto and core geometry types.
// Messages from the wire are untrusted: every From* validates and names the offending field
// (with `field` as its prefix, e.g. "target.calibration.fu") in an INVALID_ARGUMENT.
#ifndef NOCTUA_PROTO_CONVERT_GEOMETRY_CONVERT_H_
#define NOCTUA_PROTO_CONVERT_GEOMETRY_CONVERT_H_

#include <string_view>

#include "core/geometry/se3.h"
#include "core/geometry/stereo_camera.h"
#include "core/util/status.h"
#include "noctua/v1/common.pb.h"

namespace noctua {

StatusOr<StereoCalibration> FromProto(const v1::StereoCalibration& msg, std::string_view field);
void ToProto(const StereoCalibration& calib, v1::StereoCalibration* msg);

// Reads `matrix` (authoritative); translation and quaternion are ignored on input.
StatusOr<SE3> FromProto(const v1::Pose& msg, std::string_view field);
void ToProto(const SE3& pose, v1::Pose* msg);

}  // namespace noctua

#endif  // NOCTUA_PROTO_CONVERT_GEOMETRY_CONVERT_H_
