#include "core/features/surf.h"

namespace noctua {

StatusOr<SurfFeatures> DetectAndDescribeSurf(const cv::Mat& image, const SurfOptions& options) {
  NOCTUA_RETURN_IF_ERROR(options.Validate());
  NOCTUA_ASSIGN_OR_RETURN(cv::Mat grey, ToGreyFloat(image));
  NOCTUA_ASSIGN_OR_RETURN(IntegralImage integral, IntegralImage::Create(grey));
  SurfFeatures features;
  NOCTUA_ASSIGN_OR_RETURN(features.keypoints, DetectSurfKeypoints(integral, options));
  AssignSurfOrientations(integral, options.upright, &features.keypoints);
  features.descriptors = ComputeSurfDescriptors(integral, features.keypoints);
  return features;
}

}  // namespace noctua
