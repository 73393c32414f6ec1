// The Localizer of the classical rows (surf, sift, orb): the sparse stereo pipeline
// (sparse_localizer.h) with core/features' keypoints, descriptors and ratio-test matching.
// Thread-safety: as Localizer (stateless after construction).
#ifndef NOCTUA_CORE_LOCALIZE_CLASSICAL_LOCALIZER_H_
#define NOCTUA_CORE_LOCALIZE_CLASSICAL_LOCALIZER_H_

#include <memory>

#include "core/features/classical_localizer.h"
#include "core/features/feature_options.h"
#include "core/localize/localizer.h"

namespace noctua {

// INVALID_ARGUMENT for invalid options.
StatusOr<std::unique_ptr<Localizer>> CreateClassicalLocalizer(ClassicalMethod method,
                                                              const ClassicalOptions& options,
                                                              double min_depth, double max_depth);

}  // namespace noctua

#endif  // NOCTUA_CORE_LOCALIZE_CLASSICAL_LOCALIZER_H_
