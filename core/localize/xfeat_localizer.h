// The Localizers of the pretrained XFeat rows: XFeat's keypoints and descriptors
// (core/models/xfeat.h) matched by mutual nearest neighbours (method `xfeat`) or by the
// pretrained LighterGlue (`xfeat-lighterglue`, core/models/lightglue.h), through the sparse
// stereo pipeline of the classical rows (sparse_localizer.h).
// Thread-safety: as Localizer.
#ifndef NOCTUA_CORE_LOCALIZE_XFEAT_LOCALIZER_H_
#define NOCTUA_CORE_LOCALIZE_XFEAT_LOCALIZER_H_

#include <memory>
#include <string>

#include "core/features/feature_options.h"
#include "core/localize/localizer.h"

namespace noctua {

// `device` as --device takes it ("cpu", "cuda", "cuda:1"); `glue` null: mutual nearest
// neighbours. INVALID_ARGUMENT for invalid options or device; the weight files' errors as
// XFeat::Load and LightGlue::Load report them (NOT_FOUND naming tools/fetch_xfeat.sh when one
// is missing).
StatusOr<std::unique_ptr<Localizer>> CreateXFeatLocalizer(const XFeatOptions& options,
                                                          const LighterGlueOptions* glue,
                                                          const ClassicalSgbmOptions& sgbm,
                                                          double min_depth, double max_depth,
                                                          const std::string& device);

}  // namespace noctua

#endif  // NOCTUA_CORE_LOCALIZE_XFEAT_LOCALIZER_H_
