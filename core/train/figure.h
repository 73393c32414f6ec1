// The paper's Figure 4 for one pair: what each stage of a learned method sees and produces.
//
//   row 1: source (day, map) | target (night, live) | the target as FeatNet sees it (after
//          TransNet or the colourspace transform; the raw target otherwise)
//   row 2: FeatNet's score map of the source | of the target | the target's detector response
//          (per-cell spatial softmax of the detector logits), each as a heat map
//   row 3: the matches of the pair after RANSAC, source left and target right: inliers in
//          green, rejected matches in red (at most `max_lines` drawn)
// Thread-safety: not synchronised; runs the bundle like InferPairs.
#ifndef NOCTUA_CORE_TRAIN_FIGURE_H_
#define NOCTUA_CORE_TRAIN_FIGURE_H_

#include "core/config/config.h"
#include "core/data/image.h"
#include "core/data/loader.h"
#include "core/inference/model_bundle.h"
#include "core/util/status.h"

namespace noctua {

struct FigureOptions {
  int pair = 0;          // which pair of the batch
  int max_lines = 300;   // match lines drawn in row 3
};

// FAILED_PRECONDITION for a bundle without FeatNet (the classical rows have no detector maps).
StatusOr<Image> RenderPairFigure(ModelBundle& bundle, const PairBatch& batch,
                                 const NoctuaConfig& config, const FigureOptions& options = {});

}  // namespace noctua

#endif  // NOCTUA_CORE_TRAIN_FIGURE_H_
