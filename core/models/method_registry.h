// The one list of localization methods (the rows of the paper's Table 1 plus SIFT and ORB):
// their command-line names and which networks, transforms, features and losses each uses, so
// that train, eval and localize agree on what a name means. Torch-free.
//
//   featnet                FeatNet on raw day/night pairs
//   transnet               TransNet (perceptual losses only) in front of a pretrained FeatNet
//   transnet-after-featnet two stages: FeatNet; then TransNet through the frozen FeatNet
//   joint                  TransNet + FeatNet trained together on all four losses
//   surf                   classical SURF + stereo + RANSAC
//   transnet-surf          TransNet trained with perceptual + dense SURF L1 losses, then SURF
//   sumlog, sumlog-e, mlp-e  colourspace transforms trained through a frozen pretrained FeatNet
//   sift, orb              OpenCV's SIFT and ORB + stereo + RANSAC (extra classical rows)
//   xfeat                  pretrained XFeat (PyPI weights) + mutual nearest neighbours + stereo
//                          + RANSAC: what a practitioner would run instead (extra row)
//   xfeat-lighterglue      the same keypoints matched by the pretrained LighterGlue (extra row)
//   disk-lightglue         pretrained DISK matched by the pretrained LightGlue for DISK (PyPI
//                          weights) + stereo + RANSAC (extra row)
//   aliked-lightglue       pretrained ALIKED matched by the pretrained LightGlue for ALIKED
//                          (PyPI weights) + stereo + RANSAC (extra row)
// Thread-safety: immutable tables; all functions are pure.
#ifndef NOCTUA_CORE_MODELS_METHOD_REGISTRY_H_
#define NOCTUA_CORE_MODELS_METHOD_REGISTRY_H_

#include <string>
#include <string_view>
#include <vector>

#include "core/util/status.h"

namespace noctua {

enum class Method {
  kFeatNet,
  kTransNet,
  kTransNetAfterFeatNet,
  kJoint,
  kSurf,
  kTransNetSurf,
  kSumLog,
  kSumLogE,
  kMlpE,
  kSift,
  kOrb,
  kXFeat,
  kXFeatLighterGlue,
  kDiskLightGlue,
  kAlikedLightGlue,
};

// The image transform in front of the features.
enum class ImageTransform { kNone, kTransNet, kSumLog, kSumLogE, kMlpE };
// Where keypoints and descriptors come from.
enum class FeatureSource { kFeatNet, kSurf, kSift, kOrb, kXFeat, kDisk, kAliked };

// Which losses a training stage sums (weights in the "train" config section).
struct LossSet {
  bool style = false;     // Gram-matrix style loss, TransNet output vs the source (day) image
  bool content = false;   // relu3_3 content loss, TransNet output vs the target (night) image
  bool pose = false;      // pose loss of the weighted SVD estimate
  bool keypoint = false;  // keypoint loss over ground-truth inliers
  bool surf = false;      // L1 between dense SURF response maps (transnet-surf)
};

// One training stage: what is optimised, what is frozen, and the losses.
struct TrainingStage {
  bool train_transform = false;  // TransNet or the colourspace transform is optimised
  bool train_featnet = false;    // FeatNet is optimised (else frozen, if used)
  LossSet losses;
};

struct MethodInfo {
  Method method;
  std::string_view name;       // command-line name, e.g. "transnet-after-featnet"
  std::string_view table_row;  // the paper's row label, e.g. "TransNet <- FeatNet"
  ImageTransform transform;
  FeatureSource features;
  // The transform is applied to the target (night) image only (TransNet), or to both images
  // of a pair (the colourspace rows, which also feed FeatNet a grey image as three channels).
  bool transform_both_images;
  // Needs a FeatNet trained by the `featnet` method before its own training or evaluation
  // (transnet, and the colourspace rows); transnet-after-featnet trains its own in stage 1.
  bool needs_pretrained_featnet;
  int num_stages;           // 0: nothing to train (classical and pretrained rows)
  TrainingStage stages[2];  // stages[0 .. num_stages)

  bool trained() const { return num_stages > 0; }
  bool uses_featnet() const { return features == FeatureSource::kFeatNet; }
  bool uses_transnet() const { return transform == ImageTransform::kTransNet; }
  bool uses_colourspace() const {
    return transform == ImageTransform::kSumLog || transform == ImageTransform::kSumLogE ||
           transform == ImageTransform::kMlpE;
  }
};

// Every method, in the order of the paper's Table 1 (then sift, orb and the pretrained rows).
const std::vector<MethodInfo>& AllMethods();
const MethodInfo& GetMethodInfo(Method method);
std::string_view MethodName(Method method);

// INVALID_ARGUMENT listing the valid names for an unknown one.
StatusOr<Method> ParseMethod(std::string_view name);
// "featnet,joint" -> {kFeatNet, kJoint}; "all" -> every method. Duplicates are an error.
StatusOr<std::vector<Method>> ParseMethodList(std::string_view names);
// "featnet, transnet, ..." for help text.
std::string MethodNamesForHelp();

}  // namespace noctua

#endif  // NOCTUA_CORE_MODELS_METHOD_REGISTRY_H_
