#include "core/data/sgbm.h"

#include <fmt/format.h>

#include <algorithm>
#include <cstring>
#include <vector>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>

#include "core/util/cancellation.h"

namespace noctua {
namespace {

// SGBM of the whole of l and r (continuous rows of one size) into out, l.rows x l.cols.
Status Sgbm(const cv::Ptr<cv::StereoSGBM>& sgbm, const cv::Mat& l, const cv::Mat& r,
            int16_t* out) {
  cv::Mat fixed;
  sgbm->compute(l, r, fixed);
  if (fixed.type() != CV_16S || fixed.rows != l.rows || fixed.cols != l.cols) {
    return InternalError("StereoSGBM returned an unexpected matrix");
  }
  for (int y = 0; y < l.rows; ++y) {
    std::memcpy(out + static_cast<int64_t>(y) * l.cols, fixed.ptr<int16_t>(y),
                sizeof(int16_t) * l.cols);
  }
  return Status::Ok();
}

}  // namespace

int SgbmContextBelow(const SgbmParameters& p) {
  // The matching window's half height, with room for the speckle filter's regions.
  return p.block_size / 2 + 16;
}

Status RunSgbm(const uint8_t* left, const uint8_t* right, int width, int height,
               const SgbmParameters& p, int16_t* out, int64_t strip_pixels) {
  if (width <= 0 || height <= 0) {
    return InvalidArgumentError(fmt::format("sgbm: image of {} x {}", width, height));
  }
  try {
    cv::Ptr<cv::StereoSGBM> sgbm = cv::StereoSGBM::create(
        p.min_disparity, p.num_disparities, p.block_size, p.p1, p.p2, p.disp12_max_diff,
        p.pre_filter_cap, p.uniqueness_ratio, p.speckle_window_size, p.speckle_range,
        cv::StereoSGBM::MODE_SGBM);
    const cv::Mat l(height, width, CV_8UC1, const_cast<uint8_t*>(left));
    const cv::Mat r(height, width, CV_8UC1, const_cast<uint8_t*>(right));
    if (static_cast<int64_t>(width) * height <= strip_pixels) {
      return Sgbm(sgbm, l, r, out);
    }
    const int rows = static_cast<int>(std::max<int64_t>(16, strip_pixels / width));
    const int below = SgbmContextBelow(p);
    std::vector<int16_t> strip;
    for (int y0 = 0; y0 < height; y0 += rows) {
      if (y0 > 0) NOCTUA_RETURN_IF_ERROR(CheckCancelled("disparity"));
      const int y1 = std::min(height, y0 + rows);
      const int c0 = std::max(0, y0 - kSgbmContextAbove), c1 = std::min(height, y1 + below);
      strip.resize(static_cast<size_t>(c1 - c0) * width);
      NOCTUA_RETURN_IF_ERROR(Sgbm(sgbm, l.rowRange(c0, c1), r.rowRange(c0, c1), strip.data()));
      std::memcpy(out + static_cast<int64_t>(y0) * width,
                  strip.data() + static_cast<int64_t>(y0 - c0) * width,
                  sizeof(int16_t) * static_cast<size_t>(y1 - y0) * width);
    }
    return Status::Ok();
  } catch (const cv::Exception& e) {
    return InternalError(fmt::format("StereoSGBM: {}", e.what()));
  }
}

}  // namespace noctua
