// What the front ends of the pretrained sparse rows (xfeat_localizer.h, disk_localizer.h,
// aliked_localizer.h) share: the left image as their networks take it, and a network's
// keypoints and descriptors in the sparse pipeline's form.
// Thread-safety: pure functions.
#ifndef NOCTUA_CORE_LOCALIZE_PRETRAINED_FEATURES_H_
#define NOCTUA_CORE_LOCALIZE_PRETRAINED_FEATURES_H_

#include <string_view>

#include <ATen/core/Tensor.h>
#include <c10/core/Device.h>
#include <opencv2/core/mat.hpp>

#include "core/features/classical_localizer.h"
#include "core/util/status.h"

namespace noctua {

// An 8-bit grey or RGB image as 1 x C x H x W float in [0, 1] on `device`, as the packages'
// numpy entry points make it: C = 3 when `rgb` (grey repeated into three channels), else the
// image's own. INVALID_ARGUMENT "<what>: expected an 8-bit grey or RGB image" for another
// image; torch's errors as CatchTorchErrors reports them.
StatusOr<at::Tensor> ImageToTensor(const cv::Mat& image, c10::Device device, bool rgb,
                                   std::string_view what);

// N x 2 float points (x, y) and N x `dim` float descriptors, on any device, as the features of
// a `width` x `height` image; every keypoint gets `size` and angle 0 (the networks have no
// scale or orientation). Torch's errors throw (callers run it inside CatchTorchErrors).
ClassicalFeatures ToClassicalFeatures(const at::Tensor& points, const at::Tensor& descriptors,
                                      int dim, double size, int width, int height);

}  // namespace noctua

#endif  // NOCTUA_CORE_LOCALIZE_PRETRAINED_FEATURES_H_
