// SURF orientation assignment and the 64-d SURF descriptor (Bay et al. 2008).
//
// Haar wavelets are exact area integrals (IntegralImage::AreaIntegral): a wavelet of side h at
// (x, y) gives dx = mean(right half) - mean(left half) and dy = mean(bottom half) - mean(top
// half) of the h x h square centred there, in image axes (y down). Near the borders the image
// is extended by replicating its border pixels.
//
// Orientation: wavelets of side 4 s at the points (x, y) + s (i, j), i^2 + j^2 <= 36, weighted by
// a Gaussian of sigma 2.5 s; a window of pi / 3 slides around the circle in 5 degree steps and
// the orientation is the direction of the largest summed response vector.
//
// Descriptor: a 20 s square window rotated to the orientation, 20 x 20 samples s apart (4 x 4
// sub-regions of 5 x 5), wavelets of side 2 s computed in image axes and rotated into the
// window's axes, weighted by a Gaussian of sigma 3.3 s centred on the keypoint. Sub-region
// (row i, column j) holds (sum dx, sum dy, sum |dx|, sum |dy|) at entries 4 (4 i + j) .. + 3;
// the 64 values are L2-normalised (all zero stays zero).
// Thread-safety: pure functions.
#ifndef NOCTUA_CORE_FEATURES_SURF_DESCRIPTOR_H_
#define NOCTUA_CORE_FEATURES_SURF_DESCRIPTOR_H_

#include <opencv2/core/mat.hpp>
#include <vector>

#include "core/features/integral_image.h"
#include "core/features/surf_detector.h"

namespace noctua {

inline constexpr int kSurfDescriptorSize = 64;

// The Haar wavelet responses of side `side` centred on the continuous point (x, y).
struct HaarResponse {
  double dx = 0, dy = 0;
};
HaarResponse ComputeHaarResponse(const IntegralImage& integral, double x, double y, double side);

// The dominant orientation (radians, in (-pi, pi]) of a keypoint at (x, y) with scale s; 0 when
// every wavelet response vanishes (a flat neighbourhood).
double ComputeSurfOrientation(const IntegralImage& integral, double x, double y, double scale);

// The descriptor of a keypoint at (x, y) with scale s and orientation `angle` into out[64].
void ComputeSurfDescriptor(const IntegralImage& integral, double x, double y, double scale,
                           double angle, float* out);

// Sets `angle` of every keypoint (0 for all when upright).
void AssignSurfOrientations(const IntegralImage& integral, bool upright,
                            std::vector<SurfKeypoint>* keypoints);

// N x 64 CV_32F descriptors of the keypoints (their x, y, scale and angle).
cv::Mat ComputeSurfDescriptors(const IntegralImage& integral,
                               const std::vector<SurfKeypoint>& keypoints);

}  // namespace noctua

#endif  // NOCTUA_CORE_FEATURES_SURF_DESCRIPTOR_H_
