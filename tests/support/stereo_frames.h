// A rendered dataset's stereo frame as a client would send it to a Localizer: both images
// read from the UTIAS layout as RGB, with the dataset's calibration.
#ifndef NOCTUA_TESTS_SUPPORT_STEREO_FRAMES_H_
#define NOCTUA_TESTS_SUPPORT_STEREO_FRAMES_H_

#include <gtest/gtest.h>

#include "core/data/image_codec.h"
#include "core/data/utias_layout.h"
#include "core/localize/localizer.h"

namespace noctua::testing {

inline StereoFrame StereoFrameAt(const UtiasDataset& dataset, const VertexId& v) {
  StereoFrame frame;
  StatusOr<Image> left = ReadImageFile(dataset.layout.ImagePath(v, StereoSide::kLeft), 3);
  StatusOr<Image> right = ReadImageFile(dataset.layout.ImagePath(v, StereoSide::kRight), 3);
  EXPECT_TRUE(left.ok() && right.ok()) << left.status() << right.status();
  if (left.ok()) frame.left = std::move(*left);
  if (right.ok()) frame.right = std::move(*right);
  frame.calibration = dataset.calibration.stereo;
  return frame;
}

}  // namespace noctua::testing

#endif  // NOCTUA_TESTS_SUPPORT_STEREO_FRAMES_H_
