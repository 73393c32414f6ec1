#include "core/localize/pretrained_features.h"

#include <cstdint>
#include <cstring>
#include <string>

#include <ATen/ATen.h>

#include "core/models/tensor_checks.h"

namespace noctua {

StatusOr<at::Tensor> ImageToTensor(const cv::Mat& image, c10::Device device, bool rgb,
                                   std::string_view what) {
  if (image.depth() != CV_8U || (image.channels() != 1 && image.channels() != 3)) {
    return InvalidArgumentError(std::string(what) + ": expected an 8-bit grey or RGB image");
  }
  return CatchTorchErrors(what, [&]() -> StatusOr<at::Tensor> {
    const cv::Mat m = image.isContinuous() ? image : image.clone();
    // H x W x C bytes -> 1 x C x H x W; the copy to float leaves `m`'s memory behind.
    at::Tensor x = at::from_blob(const_cast<uint8_t*>(m.ptr<uint8_t>()),
                                 {1, m.rows, m.cols, m.channels()}, at::kByte)
                       .permute({0, 3, 1, 2})
                       .to(device, at::kFloat)
                       .div_(255.0);
    if (rgb && x.size(1) == 1) x = x.expand({1, 3, x.size(2), x.size(3)});
    return x;
  });
}

ClassicalFeatures ToClassicalFeatures(const at::Tensor& points, const at::Tensor& descriptors,
                                      int dim, double size, int width, int height) {
  const at::Tensor p = points.to(at::kCPU, at::kFloat).contiguous();
  const int n = static_cast<int>(p.size(0));
  const at::Tensor d = descriptors.to(at::kCPU, at::kFloat).reshape({n, dim}).contiguous();
  ClassicalFeatures f;
  f.image_width = width;
  f.image_height = height;
  const float* xy = p.data_ptr<float>();
  for (int i = 0; i < n; ++i) {
    f.points.emplace_back(xy[2 * i], xy[2 * i + 1]);
    f.sizes.push_back(size);
    f.angles.push_back(0.0);
  }
  f.descriptors = cv::Mat(n, dim, CV_32F);
  if (n > 0) std::memcpy(f.descriptors.data, d.data_ptr<float>(), sizeof(float) * n * dim);
  return f;
}

}  // namespace noctua
