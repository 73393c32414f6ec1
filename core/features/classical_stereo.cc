#include "core/features/classical_stereo.h"

#include <opencv2/core.hpp>
#include <string>

#include "core/data/sgbm.h"
#include "core/features/integral_image.h"

namespace noctua {

StatusOr<cv::Mat> ComputeClassicalDisparity(const cv::Mat& left, const cv::Mat& right,
                                            const ClassicalSgbmOptions& options) {
  NOCTUA_RETURN_IF_ERROR(options.Validate());
  if (left.empty() || right.empty() || left.size() != right.size()) {
    return InvalidArgumentError("sgbm: left and right images must be non-empty, of one size");
  }
  NOCTUA_ASSIGN_OR_RETURN(cv::Mat l8, ToGrey8(left));
  NOCTUA_ASSIGN_OR_RETURN(cv::Mat r8, ToGrey8(right));
  if (!l8.isContinuous()) l8 = l8.clone();
  if (!r8.isContinuous()) r8 = r8.clone();
  cv::Mat raw(l8.size(), CV_16SC1);  // 16 x disparity
  NOCTUA_RETURN_IF_ERROR(RunSgbm(l8.ptr<uint8_t>(), r8.ptr<uint8_t>(), l8.cols, l8.rows,
                                 SgbmParametersOf(options), raw.ptr<int16_t>()));
  try {
    cv::Mat disparity;
    raw.convertTo(disparity, CV_32F, 1.0 / 16.0);
    cv::max(disparity, options.min_value, disparity);
    return disparity;
  } catch (const cv::Exception& e) {
    return InternalError(std::string("sgbm: OpenCV: ") + e.what());
  }
}

}  // namespace noctua
