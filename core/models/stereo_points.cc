#include "core/models/stereo_points.h"

#include <ATen/ATen.h>

#include "core/models/feature_ops.h"
#include "core/models/tensor_checks.h"

namespace noctua {

StatusOr<StereoPoints> BackProjectKeypoints(const at::Tensor& points, const at::Tensor& disparity,
                                            const StereoCamera& camera) {
  NOCTUA_RETURN_IF_ERROR(CheckShape(points, "keypoints", {-1, -1, 2}));
  NOCTUA_RETURN_IF_ERROR(CheckFloating(points, "keypoints"));
  at::Tensor disp = disparity;
  if (disp.defined() && disp.dim() == 3) disp = disp.unsqueeze(1);
  NOCTUA_RETURN_IF_ERROR(CheckShape(disp, "disparity", {points.size(0), 1, -1, -1}));
  return CatchTorchErrors("back-project", [&]() -> StatusOr<StereoPoints> {
    const StereoCalibration& c = camera.calibration();
    at::Tensor d = SampleNearest(disp.to(points.device(), points.scalar_type()), points)
                       .squeeze(-1);  // (B, N)
    StereoPoints out;
    out.valid = at::isfinite(d) & (d >= camera.min_disparity()) & (d <= camera.max_disparity());
    d = at::where(out.valid, d, at::full_like(d, camera.min_disparity()));
    at::Tensor u = points.select(-1, 0), v = points.select(-1, 1);
    at::Tensor inv = c.baseline / d;
    out.points = at::stack(
        {(u - c.cu) * inv, (v - c.cv) * inv * (c.fu / c.fv), c.fu * inv}, -1);
    return out;
  });
}

at::Tensor ProjectPoints(const at::Tensor& points, const StereoCalibration& c) {
  at::Tensor x = points.select(-1, 0), y = points.select(-1, 1), z = points.select(-1, 2);
  return at::stack({c.fu * x / z + c.cu, c.fv * y / z + c.cv}, -1);
}

at::Tensor Se3ToTensor(const SE3& T, const at::TensorOptions& options) {
  const Eigen::Matrix4d M = T.Matrix();
  at::Tensor t = at::empty({4, 4}, at::TensorOptions().dtype(at::kDouble));
  auto a = t.accessor<double, 2>();
  for (int r = 0; r < 4; ++r)
    for (int k = 0; k < 4; ++k) a[r][k] = M(r, k);
  return t.to(options.device(), options.dtype().toScalarType());
}

SE3 TensorToSe3(const at::Tensor& T) {
  at::Tensor t = T.detach().to(at::kCPU, at::kDouble).contiguous();
  auto a = t.accessor<double, 2>();
  Eigen::Matrix3d R;
  Eigen::Vector3d p;
  for (int r = 0; r < 3; ++r) {
    for (int k = 0; k < 3; ++k) R(r, k) = a[r][k];
    p(r) = a[r][3];
  }
  return SE3(R, p);
}

at::Tensor TransformPoints(const at::Tensor& T, const at::Tensor& points) {
  at::Tensor R = T.narrow(-2, 0, 3).narrow(-1, 0, 3);  // (B, 3, 3) or (3, 3)
  at::Tensor t = T.narrow(-2, 0, 3).select(-1, 3);     // (B, 3) or (3,)
  at::Tensor Rp = at::matmul(points, R.transpose(-1, -2));  // (B, N, 3)
  return Rp + (T.dim() == 3 ? t.unsqueeze(1) : t);
}

}  // namespace noctua
