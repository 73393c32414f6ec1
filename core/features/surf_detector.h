// The SURF detector: box-filter Hessian responses over octaves and layers, 3 x 3 x 3
// non-maximum suppression and quadratic interpolation of position and scale.
//
// Scale space (as OpenCV's SURF): octave o has layers of filter size L = (9 + 6 l) 2^o,
// l = 0 .. octave_layers + 1 (the first and last are border layers, only compared against), on a
// grid of sampling step m = 2^o whose cell (c, r) is centred at the image point
// (c m + (m - 1) / 2, r m + (m - 1) / 2). A response exists where the whole filter lies inside
// the image. A keypoint is a response above the threshold and above its 26 neighbours (a tie
// with a neighbour goes to the one later in (layer, row, column) order, so that an exactly
// symmetric plateau keeps one point); its position and layer are refined by fitting a quadratic to
// the 3 x 3 x 3 neighbourhood (one Newton step) and it is dropped when an offset exceeds one grid
// step. Thread-safety: pure functions.
#ifndef NOCTUA_CORE_FEATURES_SURF_DETECTOR_H_
#define NOCTUA_CORE_FEATURES_SURF_DETECTOR_H_

#include <vector>

#include "core/features/feature_options.h"
#include "core/features/integral_image.h"
#include "core/features/surf_filters.h"
#include "core/util/status.h"

namespace noctua {

struct SurfKeypoint {
  double x = 0, y = 0;  // pixels, (0, 0) = centre of the top-left pixel
  double size = 0;      // interpolated filter size L
  double scale = 0;     // s = 1.2 L / 9
  double response = 0;  // interpolated det(H)
  int laplacian = 0;    // sign of the trace Dxx + Dyy: +1 for dark blobs, -1 for bright ones
  double angle = 0;     // radians in image axes (x right, y down); 0 for U-SURF
  int octave = 0;
  int layer = 0;  // the layer of the maximum before interpolation (1 .. octave_layers)
};

struct HessianResponse {
  double dxx = 0, dyy = 0, dxy = 0;
  double det = 0;    // SurfHessianDeterminant(dxx, dyy, dxy)
  double trace = 0;  // dxx + dyy
};

// The box-filter responses of `filter` placed with its top-left pixel at (x0, y0). The filter
// must lie inside the image (0 <= x0, x0 + size <= width; same for y): not checked.
HessianResponse ComputeHessianResponse(const IntegralImage& integral, const HessianFilter& filter,
                                       int x0, int y0);

// All keypoints of the image, strongest first. INVALID_ARGUMENT for invalid options.
StatusOr<std::vector<SurfKeypoint>> DetectSurfKeypoints(const IntegralImage& integral,
                                                        const SurfOptions& options);

}  // namespace noctua

#endif  // NOCTUA_CORE_FEATURES_SURF_DETECTOR_H_
