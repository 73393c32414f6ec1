// Tensor <-> OpenCV image conversions shared by inference and drawing. CPU copies; the input
// may live on any device. Thread-safe (pure functions).
#ifndef NOCTUA_CORE_INFERENCE_TENSOR_MAT_H_
#define NOCTUA_CORE_INFERENCE_TENSOR_MAT_H_

#include <ATen/core/Tensor.h>
#include <opencv2/core.hpp>

namespace noctua {

// (3, H, W) RGB in [0, 1] -> 8-bit 3-channel image (values clamped, rounded).
cv::Mat TensorToMat8(const at::Tensor& chw);
// (H, W) -> single-channel float32 image.
cv::Mat TensorToMatF(const at::Tensor& hw);

}  // namespace noctua

#endif  // NOCTUA_CORE_INFERENCE_TENSOR_MAT_H_
