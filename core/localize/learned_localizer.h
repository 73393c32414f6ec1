// The Localizer of the learned rows (featnet, transnet, transnet-after-featnet, joint,
// transnet-surf, sumlog, sumlog-e, mlp-e): SGBM disparity of each frame, then the method's
// networks from a checkpoint, dense soft matching and RANSAC (core/inference/pair_inference.h).
//
// Prepare keeps the frame's image tensor and disparity; the networks run in Match, because
// the colourspace rows transform both images of a pair together and TransNet's target
// transform depends only on the target (so a source keyframe's disparity is what caching
// saves). Networks are run one pair at a time under a mutex.
// Thread-safety: as Localizer.
#ifndef NOCTUA_CORE_LOCALIZE_LEARNED_LOCALIZER_H_
#define NOCTUA_CORE_LOCALIZE_LEARNED_LOCALIZER_H_

#include <memory>

#include "core/localize/localizer.h"

namespace noctua {

// Loads spec.checkpoint, which must hold every network of spec.method (a checkpoint written
// by `noctua train` for that method). INVALID_ARGUMENT naming the checkpoint otherwise.
StatusOr<std::unique_ptr<Localizer>> CreateLearnedLocalizer(const LocalizerSpec& spec,
                                                            const NoctuaConfig& config);

}  // namespace noctua

#endif  // NOCTUA_CORE_LOCALIZE_LEARNED_LOCALIZER_H_
