#include "core/features/integral_image.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

namespace noctua {
namespace {

std::string TypeName(const cv::Mat& m) {
  return fmt::format("depth {} with {} channels", m.depth(), m.channels());
}

}  // namespace

StatusOr<cv::Mat> ToGreyFloat(const cv::Mat& image) {
  if (image.empty()) return InvalidArgumentError("grey image: empty");
  try {
    cv::Mat out;
    switch (image.type()) {
      case CV_8UC1:
        image.convertTo(out, CV_32F, 1.0 / 255.0);
        return out;
      case CV_8UC3: {
        cv::Mat f;
        image.convertTo(f, CV_32F, 1.0 / 255.0);
        cv::cvtColor(f, out, cv::COLOR_RGB2GRAY);
        return out;
      }
      case CV_32FC1:
        return image.clone();
      case CV_32FC3:
        cv::cvtColor(image, out, cv::COLOR_RGB2GRAY);
        return out;
      default:
        return InvalidArgumentError("grey image: unsupported type " + TypeName(image) +
                                    " (need 8-bit or float, 1 or 3 channels)");
    }
  } catch (const cv::Exception& e) {
    return InternalError(std::string("grey image: OpenCV: ") + e.what());
  }
}

StatusOr<cv::Mat> ToGrey8(const cv::Mat& image) {
  if (image.empty()) return InvalidArgumentError("grey image: empty");
  try {
    cv::Mat out;
    switch (image.type()) {
      case CV_8UC1:
        return image;
      case CV_8UC3:
        cv::cvtColor(image, out, cv::COLOR_RGB2GRAY);
        return out;
      case CV_32FC1:
        image.convertTo(out, CV_8U, 255.0);
        return out;
      case CV_32FC3: {
        cv::Mat grey;
        cv::cvtColor(image, grey, cv::COLOR_RGB2GRAY);
        grey.convertTo(out, CV_8U, 255.0);
        return out;
      }
      default:
        return InvalidArgumentError("grey image: unsupported type " + TypeName(image) +
                                    " (need 8-bit or float, 1 or 3 channels)");
    }
  } catch (const cv::Exception& e) {
    return InternalError(std::string("grey image: OpenCV: ") + e.what());
  }
}

StatusOr<IntegralImage> IntegralImage::Create(const cv::Mat& grey) {
  if (grey.empty() || grey.type() != CV_32FC1) {
    return InvalidArgumentError("integral image: need a non-empty CV_32FC1 image");
  }
  const int w = grey.cols;
  const int h = grey.rows;
  std::vector<double> table(static_cast<size_t>(w + 1) * (h + 1), 0.0);
  for (int y = 0; y < h; ++y) {
    const float* row = grey.ptr<float>(y);
    const double* above = table.data() + static_cast<size_t>(y) * (w + 1);
    double* cur = table.data() + static_cast<size_t>(y + 1) * (w + 1);
    double row_sum = 0.0;
    for (int x = 0; x < w; ++x) {
      row_sum += row[x];
      cur[x + 1] = above[x + 1] + row_sum;
    }
  }
  return IntegralImage(w, h, std::move(table));
}

double IntegralImage::BoxSum(int x0, int y0, int x1, int y1) const {
  x0 = std::clamp(x0, 0, width_);
  x1 = std::clamp(x1, 0, width_);
  y0 = std::clamp(y0, 0, height_);
  y1 = std::clamp(y1, 0, height_);
  if (x1 <= x0 || y1 <= y0) return 0.0;
  return S(x1, y1) - S(x0, y1) - S(x1, y0) + S(x0, y0);
}

double IntegralImage::Integral(double x, double y) const {
  // Table coordinates: the table's corner (c, r) sits at the continuous point (c - 0.5, r - 0.5).
  const double X = x + 0.5;
  const double Y = y + 0.5;
  const int c = std::clamp(static_cast<int>(std::floor(X)), 0, width_ - 1);
  const int r = std::clamp(static_cast<int>(std::floor(Y)), 0, height_ - 1);
  // Outside [0, 1] the weights extrapolate the border cell's bilinear form (border replicate).
  const double fx = X - c;
  const double fy = Y - r;
  return (1 - fx) * (1 - fy) * S(c, r) + fx * (1 - fy) * S(c + 1, r) + (1 - fx) * fy * S(c, r + 1) +
         fx * fy * S(c + 1, r + 1);
}

}  // namespace noctua
