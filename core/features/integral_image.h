// Grey images for the feature code and their integral image (summed-area table).
//
// Pixel (x, y) is the unit square centred at (x, y) (the project's pixel convention: (0, 0) is
// the centre of the top-left pixel), so the image covers [-0.5, W - 0.5] x [-0.5, H - 0.5].
// The integral image is exact for integer boxes and, through bilinear interpolation of the
// table, for boxes with fractional corners: within one pixel the area integral of a piecewise
// constant image is bilinear in the corner. Outside the image the table is extrapolated
// linearly from its last cell, which is the area integral of the image extended by replicating
// its border pixels (what the descriptor and orientation code sample near the borders).
// Thread-safety: immutable after construction; const methods may be called concurrently.
#ifndef NOCTUA_CORE_FEATURES_INTEGRAL_IMAGE_H_
#define NOCTUA_CORE_FEATURES_INTEGRAL_IMAGE_H_

#include <opencv2/core/mat.hpp>
#include <vector>

#include "core/util/status.h"

namespace noctua {

// A one-channel CV_32F image in [0, 1] from CV_8UC1 (/ 255), CV_8UC3 (RGB, BT.601 weights,
// then / 255), CV_32FC1 (copied) or CV_32FC3 (RGB). INVALID_ARGUMENT for empty images and other
// types.
StatusOr<cv::Mat> ToGreyFloat(const cv::Mat& image);
// A one-channel CV_8U image: CV_8UC1 as is, CV_8UC3 as RGB (BT.601), CV_32F in [0, 1] scaled by
// 255 and rounded with saturation. INVALID_ARGUMENT otherwise.
StatusOr<cv::Mat> ToGrey8(const cv::Mat& image);

class IntegralImage {
 public:
  // From a CV_32FC1 image (see ToGreyFloat). INVALID_ARGUMENT for other types or empty images.
  static StatusOr<IntegralImage> Create(const cv::Mat& grey);

  int width() const { return width_; }
  int height() const { return height_; }

  // Sum of the pixels with x0 <= x < x1 and y0 <= y < y1 (clipped to the image).
  double BoxSum(int x0, int y0, int x1, int y1) const;
  // The same without clipping, for hot loops: requires 0 <= x0 <= x1 <= W, 0 <= y0 <= y1 <= H.
  double BoxSumInside(int x0, int y0, int x1, int y1) const {
    return S(x1, y1) - S(x0, y1) - S(x1, y0) + S(x0, y0);
  }

  // The area integral of the (border-replicated) image over the continuous point (x, y)'s
  // lower-left quadrant: F(x, y) = integral over [-0.5, x] x [-0.5, y] (signed for points
  // outside, so that differences give box integrals everywhere).
  double Integral(double x, double y) const;
  // Area integral over [x0, x1] x [y0, y1] in continuous coordinates.
  double AreaIntegral(double x0, double y0, double x1, double y1) const {
    return Integral(x1, y1) - Integral(x0, y1) - Integral(x1, y0) + Integral(x0, y0);
  }

 private:
  IntegralImage(int w, int h, std::vector<double> table)
      : width_(w), height_(h), table_(std::move(table)) {}
  // S(c, r): sum of pixels x < c, y < r; (W + 1) x (H + 1) entries.
  double S(int c, int r) const { return table_[static_cast<size_t>(r) * (width_ + 1) + c]; }

  int width_ = 0;
  int height_ = 0;
  std::vector<double> table_;
};

}  // namespace noctua

#endif  // NOCTUA_CORE_FEATURES_INTEGRAL_IMAGE_H_
