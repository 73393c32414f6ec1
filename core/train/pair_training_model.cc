#include "core/train/pair_training_model.h"

#include <map>
#include <optional>
#include <vector>

#include <ATen/ATen.h>
#include <fmt/format.h>
#include <torch/nn/module.h>

#include "core/data/loader.h"
#include "core/data/manifest.h"
#include "core/data/sha256.h"
#include "core/data/utias_layout.h"
#include "core/inference/checkpoint.h"
#include "core/inference/model_bundle.h"
#include "core/inference/module_state.h"
#include "core/models/device_name.h"
#include "core/train/batch_prefetcher.h"
#include "core/train/training_loop.h"
#include "core/train/training_step.h"
#include "core/util/files.h"
#include "core/util/json_fields.h"

namespace noctua {
namespace {

// The values a stage reports, in a fixed order (LossNames must not change between calls):
// its loss terms, then the statistics of the batch.
std::vector<std::string> StageLossNames(const TrainingStage& stage, bool transnet_warmup) {
  std::vector<std::string> names;
  const LossSet& l = stage.losses;
  if (l.style) names.push_back("style");
  if (l.content) names.push_back("content");
  if (l.surf) names.push_back("surf");
  if (l.keypoint) names.push_back("keypoint");
  if (l.pose) names.push_back("pose");
  if (transnet_warmup) names.push_back("transnet_warmup");
  for (const char* statistic : kPairStepStatistics) names.push_back(statistic);
  return names;
}

class StagePairTrainingModel final : public PairTrainingModel {
 public:
  StagePairTrainingModel(Method method, int stage, NoctuaConfig config, ModelBundle bundle,
                         std::unique_ptr<PairLoader> reader, std::string manifest_hash,
                         int64_t num_samples, std::string note, int64_t first_epoch)
      : method_(method),
        stage_(stage),
        first_epoch_(first_epoch),
        config_(std::move(config)),
        bundle_(std::move(bundle)),
        reader_(std::move(reader)),
        prefetcher_([r = reader_.get()](const std::vector<size_t>& i) { return r->Read(i); }),
        manifest_hash_(std::move(manifest_hash)),
        num_samples_(num_samples),
        note_(std::move(note)),
        config_json_(WriteJsonFields(config_)),
        read_ahead_(config_.data.loader.read_ahead == "on" ||
                    (config_.data.loader.read_ahead == "auto" && bundle_.device.is_cuda())) {}

  Status Init() {
    NOCTUA_ASSIGN_OR_RETURN(trainer_, StageTrainer::Create(&bundle_, stage_, config_));
    loss_names_ = StageLossNames(trainer_->stage_info(), trainer_->HasTransNetWarmup());
    return Status::Ok();
  }

  ModelBundle& bundle() override { return bundle_; }
  int64_t num_samples() const override { return num_samples_; }
  std::vector<at::Tensor> parameters() override { return trainer_->parameters(); }

  std::vector<at::Tensor> buffers() override {
    std::vector<at::Tensor> out;
    auto add = [&out](const torch::nn::Module* m) {
      if (m == nullptr) return;
      for (const at::Tensor& b : m->buffers()) out.push_back(b);
    };
    if (bundle_.transnet) add(bundle_.transnet.get());
    if (bundle_.colourspace) add(bundle_.colourspace.get());
    if (bundle_.featnet) add(bundle_.featnet.get());
    return out;
  }

  std::vector<std::string> LossNames() const override { return loss_names_; }

  Status BeginEpoch(int64_t epoch) override {
    pose_enabled_ = epoch - first_epoch_ >= config_.train.keypoint_only_epochs;
    return Status::Ok();
  }

  StatusOr<std::map<std::string, double>> ForwardBackward(const std::vector<int64_t>& ids,
                                                          double loss_scale) override {
    if (ids.empty()) return InvalidArgumentError("ForwardBackward: an empty micro-batch");
    NOCTUA_ASSIGN_OR_RETURN(std::vector<size_t> indices, Indices(ids));
    NOCTUA_ASSIGN_OR_RETURN(PairBatch batch, prefetcher_.Take(indices));
    NOCTUA_ASSIGN_OR_RETURN(StepLosses l,
                            trainer_->ForwardBackward(batch, pose_enabled_, loss_scale));
    std::map<std::string, double> out;
    for (const std::string& name : loss_names_) out[name] = 0.0;
    for (const auto& [k, v] : l.terms) out[k] = v;
    out["total"] = l.total;
    out["usable"] = l.pairs > 0 ? static_cast<double>(l.usable_pairs) / l.pairs : 0.0;
    out["inliers"] = l.mean_inliers;
    out["supervised"] = l.mean_supervised;
    out[kHasGradientValue] = l.has_gradient ? 1.0 : 0.0;
    return out;
  }

  void Prefetch(const std::vector<int64_t>& ids) override {
    if (!read_ahead_) return;
    StatusOr<std::vector<size_t>> indices = Indices(ids);
    if (indices.ok() && !indices->empty()) prefetcher_.Hint(*std::move(indices));
    // A bad id is reported by the ForwardBackward that asks for it.
  }

  Status OptimizerStep() override {
    try {
      trainer_->Step();
    } catch (const std::exception& e) {
      return InternalError(fmt::format("optimiser step: {}", e.what()));
    }
    return Status::Ok();
  }

  void ZeroGrad() override { trainer_->ZeroGrad(); }

  Status Save(const std::string& path, int64_t epoch, int64_t global_step) override {
    Checkpoint ck;
    ck.meta.method = std::string(MethodName(method_));
    ck.meta.stage = stage_;
    ck.meta.epoch = epoch;
    ck.meta.step = global_step;
    ck.meta.config_json = config_json_;
    ck.meta.manifest_hash = manifest_hash_;
    ck.meta.note = fmt::format("{}; vgg16: {}", note_, bundle_.vgg.Describe());
    SaveBundle(bundle_, &ck);
    SaveAdamState(trainer_->optimizer(), "adam", &ck);
    return WriteCheckpoint(path, ck);
  }

  Status Load(const std::string& path, int64_t* epoch, int64_t* global_step) override {
    NOCTUA_ASSIGN_OR_RETURN(Checkpoint ck, ReadCheckpoint(path));
    if (ck.meta.method != MethodName(method_) || ck.meta.stage != stage_) {
      return InvalidArgumentError(fmt::format("{}: a {} stage {} checkpoint, not {} stage {}",
                                              path, ck.meta.method, ck.meta.stage,
                                              MethodName(method_), stage_));
    }
    if (ck.meta.manifest_hash != manifest_hash_) {
      return InvalidArgumentError(fmt::format("{}: trained on another manifest", path));
    }
    NOCTUA_RETURN_IF_ERROR(LoadBundle(ck, &bundle_).WithContext(path));
    NOCTUA_RETURN_IF_ERROR(LoadAdamState("adam", ck, &trainer_->optimizer()).WithContext(path));
    *epoch = ck.meta.epoch;
    *global_step = ck.meta.step;
    return Status::Ok();
  }

 private:
  StatusOr<std::vector<size_t>> Indices(const std::vector<int64_t>& ids) const {
    std::vector<size_t> indices;
    indices.reserve(ids.size());
    for (int64_t id : ids) {
      if (id < 0 || id >= num_samples_) {
        return OutOfRangeError(fmt::format(
            "sample id {}: the manifest's train split has {} pairs to train on (job num_samples "
            "too large?)",
            id, num_samples_));
      }
      indices.push_back(static_cast<size_t>(id));
    }
    return indices;
  }

  const Method method_;
  const int stage_;
  const int64_t first_epoch_;  // of this stage
  const NoctuaConfig config_;
  ModelBundle bundle_;
  std::unique_ptr<PairLoader> reader_;
  BatchPrefetcher prefetcher_;  // reads through reader_; destroyed before it
  const std::string manifest_hash_;
  const int64_t num_samples_;
  const std::string note_;
  const std::string config_json_;
  const bool read_ahead_;  // data.loader.read_ahead for this device
  std::unique_ptr<StageTrainer> trainer_;
  std::vector<std::string> loss_names_;
  bool pose_enabled_ = true;
};

}  // namespace

namespace {

// The keys a JobSpec's model_options may set, read by the FieldVisitor JSON reader (strict:
// unknown keys and wrong types are INVALID_ARGUMENT naming the field).
struct ModelOptionsText {
  std::string manifest;
  std::string pretrained_featnet;
  std::string init_checkpoint;
  int stage = 0;

  void VisitFields(FieldVisitor& v) {
    v.Field("manifest", manifest, "the job's manifest; empty: <data_dir>/manifest.txt");
    v.Field("pretrained_featnet", pretrained_featnet, "a featnet checkpoint");
    v.Field("init_checkpoint", init_checkpoint, "start the networks from this checkpoint");
    v.Field("stage", stage, "which stage of the method this job trains");
  }
};

}  // namespace

Status ParsePairTrainingModelOptions(const std::string& text, PairTrainingModelOptions* options) {
  if (text.empty()) return Status::Ok();
  ModelOptionsText t{options->manifest, options->pretrained_featnet, options->init_checkpoint,
                     options->stage};
  NOCTUA_RETURN_IF_ERROR(ReadJsonFields(text, "model_options", &t));
  options->manifest = t.manifest;
  options->pretrained_featnet = t.pretrained_featnet;
  options->init_checkpoint = t.init_checkpoint;
  options->stage = t.stage;
  return Status::Ok();
}

StatusOr<std::unique_ptr<PairTrainingModel>> CreatePairTrainingModel(
    Method method, const NoctuaConfig& config_in, const PairTrainingModelOptions& opt) {
  const MethodInfo& info = GetMethodInfo(method);
  if (!info.trained()) {
    return InvalidArgumentError(fmt::format("method {} has nothing to train", info.name));
  }
  if (opt.stage < 0 || opt.stage >= info.num_stages) {
    return InvalidArgumentError(fmt::format("model_options.stage: {} has stages 0..{} (got {})",
                                            info.name, info.num_stages - 1, opt.stage));
  }
  const bool needs_featnet = info.needs_pretrained_featnet;
  if (needs_featnet && opt.pretrained_featnet.empty() && opt.init_checkpoint.empty()) {
    return InvalidArgumentError(fmt::format(
        "model_options.pretrained_featnet: method {} trains in front of a pretrained FeatNet",
        info.name));
  }
  // transnet-after-featnet's first stage trains FeatNet alone: a pretrained FeatNet is its
  // result, and stage 1 may start from it.
  const bool featnet_is_stage0 = opt.stage == 1 && !opt.pretrained_featnet.empty() &&
                                 info.stages[0].train_featnet && !info.stages[0].train_transform;
  if (opt.stage > 0 && opt.init_checkpoint.empty() && !featnet_is_stage0) {
    return InvalidArgumentError(fmt::format(
        "model_options.init_checkpoint: stage {} of {} starts from the previous stage's "
        "checkpoint",
        opt.stage, info.name));
  }
  if (opt.first_epoch < 0) {
    return InvalidArgumentError(fmt::format("first_epoch: {} is negative", opt.first_epoch));
  }
  NoctuaConfig config = config_in;
  config.data.loader.workers = 0;  // random access on the worker's thread
  NOCTUA_RETURN_IF_ERROR(config.Validate());

  NOCTUA_ASSIGN_OR_RETURN(const at::Device device, ParseDevice(opt.device, "device"));

  const std::string manifest_path =
      opt.manifest.empty() ? opt.data_dir + "/manifest.txt" : opt.manifest;
  NOCTUA_ASSIGN_OR_RETURN(std::string manifest_text, ReadFileToString(manifest_path));
  NOCTUA_ASSIGN_OR_RETURN(Manifest manifest, ParseManifest(manifest_text, manifest_path));
  NOCTUA_ASSIGN_OR_RETURN(UtiasDataset dataset, ReadUtiasDataset(opt.data_dir));
  NOCTUA_RETURN_IF_ERROR(CheckManifestMatches(manifest, dataset));
  const int64_t train_pairs = static_cast<int64_t>(manifest.train.size());
  if (opt.holdout_last < 0 || opt.holdout_last >= train_pairs) {
    return InvalidArgumentError(fmt::format(
        "{}: {} training pairs, {} of them held out: none left to train on", manifest_path,
        train_pairs, opt.holdout_last));
  }
  NOCTUA_ASSIGN_OR_RETURN(
      std::unique_ptr<PairLoader> reader,
      PairLoader::Create(dataset, manifest.train, config.data.loader, config.data.sgbm));

  NOCTUA_ASSIGN_OR_RETURN(ModelBundle bundle,
                          CreateModelBundle(method, config, device, /*for_training=*/true,
                                            static_cast<uint64_t>(opt.seed)));
  if (!opt.pretrained_featnet.empty()) {
    NOCTUA_RETURN_IF_ERROR(LoadPretrainedFeatNet(opt.pretrained_featnet, &bundle));
  }
  if (!opt.init_checkpoint.empty()) {
    NOCTUA_ASSIGN_OR_RETURN(Checkpoint ck, ReadCheckpoint(opt.init_checkpoint));
    NOCTUA_RETURN_IF_ERROR(LoadBundle(ck, &bundle).WithContext(opt.init_checkpoint));
  }
  auto model = std::make_unique<StagePairTrainingModel>(
      method, opt.stage, std::move(config), std::move(bundle), std::move(reader),
      Sha256Hex(manifest_text), train_pairs - opt.holdout_last, opt.checkpoint_note,
      opt.first_epoch);
  NOCTUA_RETURN_IF_ERROR(model->Init());
  return std::unique_ptr<PairTrainingModel>(std::move(model));
}

}  // namespace noctua
