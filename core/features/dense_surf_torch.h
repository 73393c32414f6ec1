// Dense, differentiable SURF responses in torch, for the TransNet + SURF loss (the extra L1 loss
// of Porav et al. between the response maps of the transformed night image and its day pair).
// docs/surf.md describes the form chosen.
//
// - Detector map: det(H) = Dxx Dyy - 0.81 Dxy^2 at every pixel for each filter size of
//   options.detector_sizes (sampling step 1, no threshold, no suppression), with exactly the box
//   filters of surf_filters.h, computed as box means (average pooling) and shifts.
// - Descriptor map: the upright SURF descriptor of fixed scale s = options.descriptor_scale at
//   every pixel: Haar wavelets of side 2 s by convolution, then (dx, dy, |dx|, |dy|) Gaussian
//   weighted (sigma 3.3 s) and summed over the 4 x 4 sub-regions of 5 x 5 samples s apart by
//   separable dilated convolutions; 64 channels in the order of surf_descriptor.h, optionally
//   normalised as v / sqrt(|v|^2 + eps^2).
// Borders replicate the image (as the classical descriptor does). Inputs are (N, 1, H, W) grey or
// (N, 3, H, W) RGB (BT.601 weights) floating tensors in [0, 1], on any device; everything is
// differentiable with respect to the input.
// Thread-safety: pure functions.
#ifndef NOCTUA_CORE_FEATURES_DENSE_SURF_TORCH_H_
#define NOCTUA_CORE_FEATURES_DENSE_SURF_TORCH_H_

#include <ATen/core/Tensor.h>

#include "core/features/feature_options.h"
#include "core/util/status.h"

namespace noctua {

// (N, 1, H, W) grey image. INVALID_ARGUMENT unless the input is a floating (N, 1|3, H, W) tensor.
StatusOr<at::Tensor> DenseSurfGrey(const at::Tensor& image);

// (N, S, H, W): det(H) for each of the S = options.detector_sizes.size() filter sizes.
StatusOr<at::Tensor> DenseSurfDetectorMap(const at::Tensor& image, const DenseSurfOptions& options);

// (N, 64, H, W) dense upright descriptors.
StatusOr<at::Tensor> DenseSurfDescriptorMap(const at::Tensor& image,
                                            const DenseSurfOptions& options);

struct DenseSurfLoss {
  at::Tensor detector;    // detector_gain * mean |det_a - det_b| (scalar)
  at::Tensor descriptor;  // mean |desc_a - desc_b| (scalar)
  at::Tensor total;       // detector_weight * detector + descriptor_weight * descriptor
};

// The L1 loss between the maps of two images of one shape (typically TransNet's output for the
// night image and the day image, whose maps need no gradient).
StatusOr<DenseSurfLoss> DenseSurfL1Loss(const at::Tensor& a, const at::Tensor& b,
                                        const DenseSurfOptions& options);

}  // namespace noctua

#endif  // NOCTUA_CORE_FEATURES_DENSE_SURF_TORCH_H_
