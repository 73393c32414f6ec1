#include "proto/convert/geometry_convert.h"

#include <array>

#include <fmt/format.h>

namespace noctua {

StatusOr<StereoCalibration> FromProto(const v1::StereoCalibration& msg, std::string_view field) {
  StereoCalibration c;
  c.fu = msg.fu();
  c.fv = msg.fv();
  c.cu = msg.cu();
  c.cv = msg.cv();
  c.baseline = msg.baseline();
  Status s = c.Validate();
  if (!s.ok()) {
    // Validate names "calibration.<field>"; replace that prefix with the caller's path.
    std::string msg_text = s.message();
    const std::string prefix = "calibration.";
    if (msg_text.rfind(prefix, 0) == 0) msg_text.erase(0, prefix.size());
    return InvalidArgumentError(fmt::format("{}.{}", field, msg_text));
  }
  return c;
}

void ToProto(const StereoCalibration& c, v1::StereoCalibration* msg) {
  msg->set_fu(c.fu);
  msg->set_fv(c.fv);
  msg->set_cu(c.cu);
  msg->set_cv(c.cv);
  msg->set_baseline(c.baseline);
}

StatusOr<SE3> FromProto(const v1::Pose& msg, std::string_view field) {
  if (msg.matrix_size() != 16) {
    return InvalidArgumentError(
        fmt::format("{}.matrix: expected 16 numbers, got {}", field, msg.matrix_size()));
  }
  std::array<double, 16> m{};
  for (int i = 0; i < 16; ++i) m[static_cast<size_t>(i)] = msg.matrix(i);
  StatusOr<SE3> T = SE3::FromRowMajor(m);
  if (!T.ok()) return T.status().WithContext(fmt::format("{}.matrix", field));
  return T;
}

void ToProto(const SE3& pose, v1::Pose* msg) {
  msg->clear_matrix();
  for (double v : pose.RowMajor()) msg->add_matrix(v);
  msg->clear_translation();
  for (int i = 0; i < 3; ++i) msg->add_translation(pose.translation()(i));
  const Eigen::Quaterniond q = pose.Quaternion();
  msg->clear_quaternion();
  msg->add_quaternion(q.w());
  msg->add_quaternion(q.x());
  msg->add_quaternion(q.y());
  msg->add_quaternion(q.z());
}

}  // namespace noctua
