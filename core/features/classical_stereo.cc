#include "core/features/classical_stereo.h"

#include <opencv2/calib3d.hpp>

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
  try {
    cv::Ptr<cv::StereoSGBM> sgbm = cv::StereoSGBM::create(
        options.min_disparity, options.num_disparities, options.block_size, options.p1, options.p2,
        options.disp12_max_diff, options.pre_filter_cap, options.uniqueness_ratio,
        options.speckle_window_size, options.speckle_range, cv::StereoSGBM::MODE_SGBM);
    cv::Mat raw;
    sgbm->compute(l8, r8, raw);  // CV_16S, 16 x disparity
    cv::Mat disparity;
    raw.convertTo(disparity, CV_32F, 1.0 / 16.0);
    cv::max(disparity, options.min_value, disparity);
    return disparity;
  } catch (const cv::Exception& e) {
    return InternalError(std::string("sgbm: OpenCV: ") + e.what());
  }
}

}  // namespace noctua
