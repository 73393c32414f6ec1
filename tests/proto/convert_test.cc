#include <cmath>

#include <gtest/gtest.h>

#include "proto/convert/geometry_convert.h"
#include "proto/convert/status_convert.h"

namespace noctua {
namespace {

TEST(StatusConvertTest, EveryCodeRoundTripsThroughGrpc) {
  for (int c = 1; c <= 16; ++c) {
    const Status s(static_cast<StatusCode>(c), "message " + std::to_string(c));
    const grpc::Status g = ToGrpcStatus(s);
    EXPECT_EQ(static_cast<int>(g.error_code()), c);
    EXPECT_EQ(g.error_message(), s.message());
    EXPECT_EQ(FromGrpcStatus(g), s);
  }
  EXPECT_TRUE(ToGrpcStatus(Status::Ok()).ok());
  EXPECT_TRUE(FromGrpcStatus(grpc::Status::OK).ok());
  // The gRPC enum's own names agree with ours (not just the numbers we chose).
  EXPECT_EQ(ToGrpcStatus(InvalidArgumentError("x")).error_code(),
            grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(ToGrpcStatus(UnauthenticatedError("x")).error_code(),
            grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(ToGrpcStatus(ResourceExhaustedError("x")).error_code(),
            grpc::StatusCode::RESOURCE_EXHAUSTED);
}

TEST(GeometryConvertTest, CalibrationValidatedWithFieldPath) {
  v1::StereoCalibration msg;
  ToProto(StereoCalibration{}, &msg);
  StatusOr<StereoCalibration> ok = FromProto(msg, "target.calibration");
  ASSERT_TRUE(ok.ok());
  EXPECT_EQ(ok->fu, StereoCalibration{}.fu);

  msg.set_fv(std::nan(""));
  StatusOr<StereoCalibration> bad = FromProto(msg, "target.calibration");
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(bad.status().message().rfind("target.calibration.fv: must be finite", 0), 0u)
      << bad.status();

  v1::StereoCalibration empty;  // all zeros: proto3 defaults must not pass as a calibration
  EXPECT_FALSE(FromProto(empty, "c").ok());
}

TEST(GeometryConvertTest, PoseRoundTripAndValidation) {
  const SE3 T(RotationFromRollPitchYaw(0.1, -0.2, 0.3), Eigen::Vector3d(1, 2, 3));
  v1::Pose msg;
  ToProto(T, &msg);
  ASSERT_EQ(msg.matrix_size(), 16);
  ASSERT_EQ(msg.translation_size(), 3);
  ASSERT_EQ(msg.quaternion_size(), 4);
  EXPECT_EQ(msg.matrix(3), 1.0);  // row-major
  EXPECT_EQ(msg.translation(2), 3.0);
  const Eigen::Quaterniond q(msg.quaternion(0), msg.quaternion(1), msg.quaternion(2),
                             msg.quaternion(3));
  EXPECT_LT((q.toRotationMatrix() - T.rotation()).cwiseAbs().maxCoeff(), 1e-12);
  StatusOr<SE3> back = FromProto(msg, "pose");
  ASSERT_TRUE(back.ok());
  EXPECT_LT((back->Matrix() - T.Matrix()).cwiseAbs().maxCoeff(), 1e-12);

  msg.mutable_matrix()->RemoveLast();
  EXPECT_NE(FromProto(msg, "pose").status().message().find("pose.matrix: expected 16"),
            std::string::npos);
}

}  // namespace
}  // namespace noctua
