// LightGlue (core/models/lightglue.h) as the matcher of a sparse row: the pretrained rows that
// match with it (xfeat-lighterglue, disk-lightglue, aliked-lightglue) hand it their keypoints
// and descriptors in the sparse pipeline's form.
// Thread-safety: pure functions; LightGlue::Match may run concurrently.
#ifndef NOCTUA_CORE_LOCALIZE_LIGHTGLUE_MATCHING_H_
#define NOCTUA_CORE_LOCALIZE_LIGHTGLUE_MATCHING_H_

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include <c10/core/Device.h>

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

// A pretrained row's LightGlue and the row's model version, which names both weight files.
struct RowLightGlue {
  LightGlue glue;
  std::string version;  // "<row>@<network file's sha256, 12 hex>+<LightGlue file's>"
};

// Loads the LightGlue of `glue_path` on `device` for the row `row` whose network, `network`
// (in messages), reads `net_path` and gives `descriptor_dim`-d descriptors: INVALID_ARGUMENT
// when that LightGlue takes another width; LightGlue::Load's and the files' errors.
StatusOr<RowLightGlue> LoadRowLightGlue(std::string_view row, std::string_view network,
                                        int64_t descriptor_dim, const std::string& net_path,
                                        const std::string& glue_path, c10::Device device);

}  // namespace noctua

#endif  // NOCTUA_CORE_LOCALIZE_LIGHTGLUE_MATCHING_H_
