// Batched, differentiable weighted SVD pose for training (the torch twin of svd_pose.h,
// which documents the math). Gradients flow to the points and the weights through
// torch's SVD backward, which needs distinct singular values: well-spread, non-planar
// point sets (the usual case for hundreds of matched keypoints).
// Thread-safety: pure function.
#ifndef NOCTUA_CORE_GEOMETRY_SVD_POSE_TORCH_H_
#define NOCTUA_CORE_GEOMETRY_SVD_POSE_TORCH_H_

#include <ATen/core/Tensor.h>

#include "core/util/status.h"

namespace noctua {

struct BatchedPose {
  at::Tensor rotation;     // (B, 3, 3)
  at::Tensor translation;  // (B, 3)
};

// source, target: (B, N, 3) floating tensors on one device; weights: (B, N), >= 0.
// Returns the poses with target ~= R source + t per batch element. INVALID_ARGUMENT for
// shapes, dtypes or devices that do not match. A batch element whose weights sum to zero
// gets a finite but meaningless pose: callers mask such elements out of the loss.
StatusOr<BatchedPose> WeightedSvdPoseBatched(const at::Tensor& source, const at::Tensor& target,
                                             const at::Tensor& weights);

}  // namespace noctua

#endif  // NOCTUA_CORE_GEOMETRY_SVD_POSE_TORCH_H_
