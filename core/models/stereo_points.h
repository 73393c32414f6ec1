// Batched stereo back-projection of keypoints (paper eq. inverse_model) with disparity looked
// up at the nearest pixel, as the public code does:
//   x = b (u - cu) / d,  y = b (fu / fv) (v - cv) / d,  z = fu b / d.
// Differentiable in (u, v); the disparity is data. A point whose disparity is outside the
// camera's valid range (depth outside [min_depth, max_depth], or not finite) is marked
// invalid and gets the stand-in disparity fu b / max_depth (a finite point), only so that no
// NaN or inf enters later sums: its match weight must be 0 (MatchPair does this).
// Thread-safety: pure functions.
#ifndef NOCTUA_CORE_MODELS_STEREO_POINTS_H_
#define NOCTUA_CORE_MODELS_STEREO_POINTS_H_

#include <ATen/core/Tensor.h>

#include "core/geometry/se3.h"
#include "core/geometry/stereo_camera.h"
#include "core/util/status.h"

namespace noctua {

struct StereoPoints {
  at::Tensor points;  // (B, N, 3) left-camera frame, metres
  at::Tensor valid;   // (B, N) bool
};

// points (B, N, 2) (u, v) in pixels of the image the disparity belongs to; disparity
// (B, H, W) or (B, 1, H, W), in pixels, at the resolution of `camera`'s calibration (use
// StereoCalibration::Scaled for resized images).
StatusOr<StereoPoints> BackProjectKeypoints(const at::Tensor& points, const at::Tensor& disparity,
                                            const StereoCamera& camera);

// (B, N, 3) -> (B, N, 2) pixel coordinates u = fu x / z + cu, v = fv y / z + cv.
at::Tensor ProjectPoints(const at::Tensor& points, const StereoCalibration& calibration);

// 4 x 4 tensor of an SE3, and back (the top 3 x 4 of a 4 x 4 tensor).
at::Tensor Se3ToTensor(const SE3& T, const at::TensorOptions& options);
SE3 TensorToSe3(const at::Tensor& T);
// (B, N, 3) points transformed by (B, 4, 4) transforms (or one 4 x 4 for all): R p + t.
at::Tensor TransformPoints(const at::Tensor& T, const at::Tensor& points);

}  // namespace noctua

#endif  // NOCTUA_CORE_MODELS_STEREO_POINTS_H_
