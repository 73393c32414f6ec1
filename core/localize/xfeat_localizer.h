// The Localizer of the pretrained XFeat row (method `xfeat`): XFeat's keypoints and descriptors
// (core/models/xfeat.h) matched by mutual nearest neighbours, through the sparse stereo
// pipeline of the classical rows (sparse_localizer.h).
// Thread-safety: as Localizer.
#ifndef NOCTUA_CORE_LOCALIZE_XFEAT_LOCALIZER_H_
#define NOCTUA_CORE_LOCALIZE_XFEAT_LOCALIZER_H_

#include <memory>
#include <string>

#include "core/features/feature_options.h"
#include "core/localize/localizer.h"

namespace noctua {

// `device` as --device takes it ("cpu", "cuda", "cuda:1"). INVALID_ARGUMENT for invalid
// options or device; the weight file's errors as XFeat::Load reports them (NOT_FOUND naming
// tools/fetch_xfeat.sh when it is missing).
StatusOr<std::unique_ptr<Localizer>> CreateXFeatLocalizer(const XFeatOptions& options,
                                                          const ClassicalSgbmOptions& sgbm,
                                                          double min_depth, double max_depth,
                                                          const std::string& device);

}  // namespace noctua

#endif  // NOCTUA_CORE_LOCALIZE_XFEAT_LOCALIZER_H_
