#include "tests/localize_service/test_pairs.h"

#include <cstring>
#include <map>
#include <mutex>
#include <tuple>

#include "core/data/image_codec.h"
#include "proto/convert/geometry_convert.h"
#include "tests/surf/synthetic_scene.h"

namespace noctua::testing {
namespace {

constexpr double kPi = 3.14159265358979323846;

Image FromMat(const cv::Mat& m) {
  Image image(m.cols, m.rows, 1);
  for (int y = 0; y < m.rows; ++y) std::memcpy(image.row(y), m.ptr<uint8_t>(y), image.row_bytes());
  return image;
}

StereoFrame Render(const std::vector<TexturedRect>& scene, const StereoCamera& camera,
                   const SE3& T_camera_scene) {
  const RenderedStereo r = RenderStereo(scene, camera, 128, 96, T_camera_scene);
  StereoFrame f;
  f.left = FromMat(r.left);
  f.right = FromMat(r.right);
  f.calibration = camera.calibration();
  return f;
}

}  // namespace

TestPair MakeTestPair(double forward_m, double right_m, double yaw_deg) {
  // Rendering takes a moment: tests ask for the same few pairs again and again.
  static std::mutex mu;
  static std::map<std::tuple<double, double, double>, TestPair> cache;
  std::lock_guard<std::mutex> lock(mu);
  const auto key = std::make_tuple(forward_m, right_m, yaw_deg);
  auto it = cache.find(key);
  if (it != cache.end()) return it->second;

  const StereoCamera camera = *StereoCamera::Create(TestCalibration());
  const std::vector<TexturedRect> scene = RoomScene();
  // The target camera's pose in the source frame: R_st (yaw about y, the camera's down axis),
  // centre c; then T_ts = (R_st, c)^-1.
  const Eigen::Matrix3d R_st = RotationFromRollPitchYaw(0.0, yaw_deg * kPi / 180.0, 0.0);
  const Eigen::Vector3d c(right_m, 0.0, forward_m);
  const SE3 T_ts(R_st.transpose(), -(R_st.transpose() * c));
  TestPair pair;
  pair.source = Render(scene, camera, SE3());
  pair.target = Render(scene, camera, T_ts);
  pair.T_target_source = T_ts;
  cache.emplace(key, pair);
  return pair;
}

void EncodePngPair(const StereoFrame& frame, v1::StereoPair* msg) {
  msg->mutable_left()->set_encoded(*EncodePng(frame.left));
  msg->mutable_right()->set_encoded(*EncodePng(frame.right));
  ToProto(frame.calibration, msg->mutable_calibration());
}

v1::LocalizePairRequest PngRequest(const TestPair& pair) {
  v1::LocalizePairRequest request;
  EncodePngPair(pair.source, request.mutable_source());
  EncodePngPair(pair.target, request.mutable_target());
  return request;
}

}  // namespace noctua::testing
