// Nearest-neighbour descriptor matching with Lowe's ratio test, brute force and deterministic.
// Thread-safety: pure functions.
#ifndef NOCTUA_CORE_FEATURES_FEATURE_MATCHING_H_
#define NOCTUA_CORE_FEATURES_FEATURE_MATCHING_H_

#include <opencv2/core/mat.hpp>
#include <vector>

#include "core/util/status.h"

namespace noctua {

struct FeatureMatch {
  int query = -1;       // row in the query (source) descriptors
  int train = -1;       // row in the train (target) descriptors
  double distance = 0;  // L2 distance, or the Hamming distance in bits
};

// For every query row, the nearest train row, kept when its distance is below `ratio` times the
// second nearest (a query with a single candidate is dropped: the test cannot be made).
// Float descriptors (CV_32F, equal column counts) use the L2 distance. With class vectors (one
// entry per row; both empty to disable), only rows of equal class are candidates: SURF's sign of
// the Laplacian. INVALID_ARGUMENT for mismatched types, widths or class vector sizes.
StatusOr<std::vector<FeatureMatch>> RatioTestMatch(const cv::Mat& query, const cv::Mat& train,
                                                   double ratio,
                                                   const std::vector<int>& query_classes = {},
                                                   const std::vector<int>& train_classes = {});

// The same for binary descriptors (CV_8U rows, e.g. ORB's 32 bytes) with the Hamming distance.
StatusOr<std::vector<FeatureMatch>> RatioTestMatchHamming(const cv::Mat& query,
                                                          const cv::Mat& train, double ratio);

}  // namespace noctua

#endif  // NOCTUA_CORE_FEATURES_FEATURE_MATCHING_H_
