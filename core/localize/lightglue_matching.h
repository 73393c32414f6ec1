// LightGlue (core/models/lightglue.h) as the matcher of a sparse row: the pretrained rows that
// match with it (xfeat-lighterglue, disk-lightglue, aliked-lightglue) hand it their keypoints
// and descriptors in the sparse pipeline's form.
// Thread-safety: pure function; LightGlue::Match may run concurrently.
#ifndef NOCTUA_CORE_LOCALIZE_LIGHTGLUE_MATCHING_H_
#define NOCTUA_CORE_LOCALIZE_LIGHTGLUE_MATCHING_H_

#include <string_view>
#include <vector>

#include "core/features/classical_localizer.h"
#include "core/features/feature_matching.h"
#include "core/models/lightglue.h"
#include "core/util/status.h"

namespace noctua {

// Matches of source rows to target rows. FeatureMatch holds a distance: 1 - the match
// probability keeps "smaller is better". INVALID_ARGUMENT ("<what>: ...") when a descriptor
// matrix is not continuous CV_32F of the network's input width; LightGlue::Match's errors.
StatusOr<std::vector<FeatureMatch>> MatchWithLightGlue(const LightGlue& net,
                                                       const LightGlueParams& params,
                                                       const ClassicalFeatures& source,
                                                       const ClassicalFeatures& target,
                                                       std::string_view what);

}  // namespace noctua

#endif  // NOCTUA_CORE_LOCALIZE_LIGHTGLUE_MATCHING_H_
