// SURF in one call: grey conversion, integral image, detection, orientation, descriptors.
// The pieces are in surf_detector.h and surf_descriptor.h; docs/surf.md explains the choices.
// Thread-safety: pure function; run one per thread for parallelism.
#ifndef NOCTUA_CORE_FEATURES_SURF_H_
#define NOCTUA_CORE_FEATURES_SURF_H_

#include <opencv2/core/mat.hpp>
#include <vector>

#include "core/features/feature_options.h"
#include "core/features/surf_descriptor.h"
#include "core/features/surf_detector.h"
#include "core/util/status.h"

namespace noctua {

struct SurfFeatures {
  std::vector<SurfKeypoint> keypoints;  // strongest first
  cv::Mat descriptors;                  // keypoints.size() x 64, CV_32F, rows L2-normalised
};

// `image`: any type ToGreyFloat accepts (8-bit or float in [0, 1], grey or RGB).
// INVALID_ARGUMENT for unsupported images or invalid options.
StatusOr<SurfFeatures> DetectAndDescribeSurf(const cv::Mat& image, const SurfOptions& options);

}  // namespace noctua

#endif  // NOCTUA_CORE_FEATURES_SURF_H_
