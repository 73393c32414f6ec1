// The box filters of SURF's Hessian: approximations of the Gaussian second derivatives Dxx, Dyy,
// Dxy (Bay et al., "SURF: Speeded Up Robust Features", CVIU 2008).
//
// A filter of size L = m B, with B = 9 + 6 k the base size (9, 15, 21, ...) and m = 2^octave, is
// the base filter with every pixel replaced by an m x m block. The base filter has lobes of
// l0 = B / 3 pixels (odd): Dxx has three lobes side by side, each l0 wide and 2 l0 - 1 tall,
// centred vertically, weights +1, -2, +1; Dyy is its transpose; Dxy has four l0 x l0 squares
// around the centre with a one-pixel gap on the centre row and column, weights +1 (top-left,
// bottom-right) and -1. Each box's weight is divided by the box's area, so a response is a sum
// of box means (scale-normalised: comparable across sizes). The 9 x 9 filters match sigma = 1.2,
// and scale s = 1.2 L / 9.
//
// The filter's top-left pixel is (x0, y0); its centre is at (x0 + (L - 1) / 2, y0 + (L - 1) / 2).
// Thread-safety: pure functions and value types.
#ifndef NOCTUA_CORE_FEATURES_SURF_FILTERS_H_
#define NOCTUA_CORE_FEATURES_SURF_FILTERS_H_

#include <vector>

#include "core/util/status.h"

namespace noctua {

// A box of pixels x0 <= x < x1, y0 <= y < y1 relative to the filter's top-left pixel, and the
// weight that multiplies its pixel sum (the lobe weight over the box's area).
struct SurfBox {
  int x0, y0, x1, y1;
  double weight;
};

struct HessianFilter {
  int size = 0;  // L
  std::vector<SurfBox> dxx, dyy, dxy;
};

// The filter of size L = m (9 + 6 k), m a power of two. INVALID_ARGUMENT for other sizes.
StatusOr<HessianFilter> MakeHessianFilter(int size);

// The scale of a filter size: s = 1.2 L / 9.
inline double SurfScaleFromSize(double size) { return 1.2 * size / 9.0; }

// The SURF Hessian determinant with the 0.9 correction of the Dxy approximation, as OpenCV
// computes it: Dxx Dyy - 0.81 Dxy^2.
inline double SurfHessianDeterminant(double dxx, double dyy, double dxy) {
  return dxx * dyy - 0.81 * dxy * dxy;
}

}  // namespace noctua

#endif  // NOCTUA_CORE_FEATURES_SURF_FILTERS_H_
