// Stereo pairs with exactly known geometry for the localization service tests: the ray-traced
// textured room of tests/surf/synthetic_scene.h (128 x 96, fu = fv = 100, baseline 0.4 m),
// seen from a source camera at the origin and a target camera moved by a known T_ts.
#ifndef NOCTUA_TESTS_LOCALIZE_SERVICE_TEST_PAIRS_H_
#define NOCTUA_TESTS_LOCALIZE_SERVICE_TEST_PAIRS_H_

#include <string>

#include "core/geometry/se3.h"
#include "core/localize/localizer.h"
#include "noctua/v1/localization.pb.h"

namespace noctua::testing {

struct TestPair {
  StereoFrame source;
  StereoFrame target;
  SE3 T_target_source;  // the truth: p_t = T p_s
};

// The target camera `forward_m` ahead, `right_m` to the right and yawed `yaw_deg` about the
// camera's y axis, relative to the source camera. Grey 8-bit images.
TestPair MakeTestPair(double forward_m = 0.3, double right_m = 0.1, double yaw_deg = 3.0);

// A pair as PNG bytes with its calibration.
void EncodePngPair(const StereoFrame& frame, v1::StereoPair* msg);

// A LocalizePair request with both pairs as PNG.
v1::LocalizePairRequest PngRequest(const TestPair& pair);

}  // namespace noctua::testing

#endif  // NOCTUA_TESTS_LOCALIZE_SERVICE_TEST_PAIRS_H_
