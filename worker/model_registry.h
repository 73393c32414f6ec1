// The models a worker can train, by the name a JobSpec gives (spec.model). A factory builds
// a fresh, initialised DataParallelModel for one job; the worker calls it at the start of a
// round that begins without a checkpoint, and once before loading one.
//
// Adding a model: write a factory and register it in DefaultModelRegistry()
// (worker/default_models.cc). Every rank calls the factory with the same context.
// Thread-safety: register everything before use; Create() is then safe to call concurrently.
#ifndef NOCTUA_WORKER_MODEL_REGISTRY_H_
#define NOCTUA_WORKER_MODEL_REGISTRY_H_

#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "core/config/config.h"
#include "core/train/train_step.h"
#include "core/util/status.h"

namespace noctua {

struct ModelContext {
  std::string model;          // the registry name
  std::string model_options;  // spec.model_options: JSON object text, or empty
  const NoctuaConfig* config = nullptr;  // spec.config_json parsed and validated
  std::string data_path;      // spec.data_path
  std::string device = "cpu"; // "cpu", "cuda:0", ...
  int64_t seed = 0;           // config->train.seed
  int rank = 0, world_size = 1;  // of the round being set up (informational)
  // The job's stages (spec.num_stages) and the one this round trains. A later stage starts
  // from `stage_init_checkpoint`, the checkpoint the round restores (the previous stage's last
  // one, or this stage's latest); its epochs count from `stage_first_epoch` (the warm-up of
  // train.keypoint_only_epochs is each stage's first epochs). A factory without stages
  // refuses num_stages > 1.
  int num_stages = 1;
  int stage = 0;
  std::string stage_init_checkpoint;
  int64_t stage_first_epoch = 0;
};

using ModelFactory =
    std::function<StatusOr<std::unique_ptr<DataParallelModel>>(const ModelContext& context)>;

class ModelRegistry {
 public:
  void Register(const std::string& name, ModelFactory factory);
  // NOT_FOUND naming the known models for an unknown name; the factory's error otherwise.
  StatusOr<std::unique_ptr<DataParallelModel>> Create(const ModelContext& context) const;
  std::vector<std::string> names() const;

 private:
  std::map<std::string, ModelFactory> factories_;
};

// What noctua-worker serves: "toy-regression" and the learning pipeline's models.
ModelRegistry DefaultModelRegistry();

// The factory of "toy-regression" (worker/toy_regression.h).
StatusOr<std::unique_ptr<DataParallelModel>> MakeToyRegressionModel(const ModelContext& context);

}  // namespace noctua

#endif  // NOCTUA_WORKER_MODEL_REGISTRY_H_
