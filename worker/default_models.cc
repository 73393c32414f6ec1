// The model registry noctua-worker uses. The learning pipeline's models register here as
// they land (one line each), e.g.
//   registry.Register("joint", MakeJointModel);   // core/train: TransNet + FeatNet
#include "worker/model_registry.h"

namespace noctua {

ModelRegistry DefaultModelRegistry() {
  ModelRegistry registry;
  registry.Register("toy-regression", MakeToyRegressionModel);
  return registry;
}

}  // namespace noctua
