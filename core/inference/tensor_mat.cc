#include "core/inference/tensor_mat.h"

#include <cstring>

#include <ATen/ATen.h>

namespace noctua {

cv::Mat TensorToMat8(const at::Tensor& chw) {
  at::Tensor hwc = (chw.detach().to(at::kCPU, at::kFloat).clamp(0, 1) * 255.0)
                       .round()
                       .to(at::kByte)
                       .permute({1, 2, 0})
                       .contiguous();
  cv::Mat m(static_cast<int>(hwc.size(0)), static_cast<int>(hwc.size(1)), CV_8UC3);
  std::memcpy(m.data, hwc.data_ptr(), static_cast<size_t>(hwc.numel()));
  return m;
}

cv::Mat TensorToMatF(const at::Tensor& hw) {
  at::Tensor c = hw.detach().to(at::kCPU, at::kFloat).contiguous();
  cv::Mat m(static_cast<int>(c.size(0)), static_cast<int>(c.size(1)), CV_32FC1);
  std::memcpy(m.data, c.data_ptr(), static_cast<size_t>(c.numel()) * sizeof(float));
  return m;
}

}  // namespace noctua
