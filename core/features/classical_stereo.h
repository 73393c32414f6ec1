// Stereo disparity for the classical rows: cv::StereoSGBM with the public code's parameters
// (docs/data.md, Disparity). Used by LocalizeClassical when the caller passes no disparity of
// its own (the data pipeline's disparities can be passed instead).
// Thread-safety: pure function (a StereoSGBM object per call).
#ifndef NOCTUA_CORE_FEATURES_CLASSICAL_STEREO_H_
#define NOCTUA_CORE_FEATURES_CLASSICAL_STEREO_H_

#include <opencv2/core/mat.hpp>

#include "core/features/feature_options.h"
#include "core/util/status.h"

namespace noctua {

// Left-reference disparity in pixels (CV_32FC1, same size as the images): SGBM on the grey
// images (any type ToGrey8 accepts), divided by 16, values below options.min_value (including
// SGBM's invalid -1) clamped to min_value. INVALID_ARGUMENT for empty or mismatched images.
StatusOr<cv::Mat> ComputeClassicalDisparity(const cv::Mat& left, const cv::Mat& right,
                                            const ClassicalSgbmOptions& options);

}  // namespace noctua

#endif  // NOCTUA_CORE_FEATURES_CLASSICAL_STEREO_H_
