#include "core/inference/model_bundle.h"

#include <ATen/ATen.h>
#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include "core/config/config.h"
#include "core/inference/module_state.h"

namespace noctua {

void ModelBundle::SetTraining(bool training) {
  if (transnet) transnet->train(training);
  if (colourspace) colourspace->train(training);
  if (featnet) featnet->train(training);
  if (loss_network) loss_network->eval();  // fixed
}

std::vector<at::Tensor> ModelBundle::StageParameters(const TrainingStage& stage) const {
  std::vector<at::Tensor> out;
  auto add = [&out](const std::vector<at::Tensor>& ps) { out.insert(out.end(), ps.begin(), ps.end()); };
  if (stage.train_transform) {
    if (transnet) add(transnet->parameters());
    if (colourspace) add(colourspace->parameters());
  }
  if (stage.train_featnet && featnet) add(featnet->parameters());
  return out;
}

StatusOr<ModelBundle> CreateModelBundle(Method method, const NoctuaConfig& config,
                                        const at::Device& device, bool for_training,
                                        uint64_t seed) {
  const MethodInfo& info = GetMethodInfo(method);
  ModelBundle b;
  b.method = method;
  b.device = device;
  at::manual_seed(seed);  // module constructors draw their initial weights from it
  NOCTUA_ASSIGN_OR_RETURN(ResolvedVgg16Weights vgg, ResolveVgg16Weights(config.models.vgg));
  b.vgg = vgg.info;
  if (info.uses_transnet()) b.transnet = TransNet(config.models.TransNetOutputMode());
  if (info.uses_colourspace()) {
    NOCTUA_ASSIGN_OR_RETURN(b.colourspace, MakeColourspace(info.transform));
  }
  if (info.uses_featnet()) {
    NOCTUA_ASSIGN_OR_RETURN(b.featnet, MakeFeatNet(vgg, config.models.FeatNet(), seed));
    b.featnet->set_recompute(config.models.RecomputeDecoders(), config.models.RecomputeBlocks());
  }
  bool perceptual = false;
  for (int s = 0; s < info.num_stages; ++s) {
    perceptual |= info.stages[s].losses.style || info.stages[s].losses.content;
  }
  if (for_training && perceptual) {
    NOCTUA_ASSIGN_OR_RETURN(b.loss_network, MakeLossNetwork(vgg));
    b.loss_network->vgg().set_recompute_blocks(config.models.RecomputeBlocks());
  }
  if (b.transnet) b.transnet->to(device);
  if (b.colourspace) b.colourspace->to(device);
  if (b.featnet) b.featnet->to(device);
  if (b.loss_network) b.loss_network->to(device);
  return b;
}

void SaveBundle(const ModelBundle& b, Checkpoint* ck) {
  if (b.transnet) SaveModuleState(*b.transnet, "transnet", ck);
  if (b.colourspace) SaveModuleState(*b.colourspace, "colourspace", ck);
  if (b.featnet) SaveModuleState(*b.featnet, "featnet", ck);
}

Status LoadBundle(const Checkpoint& ck, ModelBundle* b) {
  if (b->transnet) NOCTUA_RETURN_IF_ERROR(LoadModuleState("transnet", ck, b->transnet.get()));
  if (b->colourspace) {
    NOCTUA_RETURN_IF_ERROR(LoadModuleState("colourspace", ck, b->colourspace.get()));
  }
  if (b->featnet) NOCTUA_RETURN_IF_ERROR(LoadModuleState("featnet", ck, b->featnet.get()));
  return Status::Ok();
}

Status LoadPretrainedFeatNet(const std::string& path, ModelBundle* b) {
  if (!b->featnet) {
    return FailedPreconditionError(
        fmt::format("method {} has no FeatNet to load", MethodName(b->method)));
  }
  NOCTUA_ASSIGN_OR_RETURN(Checkpoint ck, ReadCheckpoint(path));
  if (!HasModuleState("featnet", ck)) {
    return InvalidArgumentError(fmt::format("{}: holds no FeatNet (method {})", path, ck.meta.method));
  }
  return LoadModuleState("featnet", ck, b->featnet.get()).WithContext(path);
}

StatusOr<NoctuaConfig> ConfigForCheckpoint(const Checkpoint& ck, const NoctuaConfig& config) {
  if (ck.meta.config_json.empty()) return config;
  NOCTUA_ASSIGN_OR_RETURN(NoctuaConfig trained,
                          ParseConfig(ck.meta.config_json, "the checkpoint's config"));
  const nlohmann::json raw = nlohmann::json::parse(ck.meta.config_json, nullptr, false);
  auto has = [&](const char* field) {
    return raw.is_object() && raw.contains("models") && raw["models"].is_object() &&
           raw["models"].contains(field);
  };
  NoctuaConfig out = config;
  out.models.transnet_output = trained.models.transnet_output;
  out.models.featnet_score = trained.models.featnet_score;
  // Fields newer than the checkpoint: it was trained the way things were before them.
  out.models.descriptor_norm = has("descriptor_norm") ? trained.models.descriptor_norm : "none";
  out.models.decoder_norm = has("decoder_norm") ? trained.models.decoder_norm : "batch";
  out.train.match_temperature = trained.train.match_temperature;
  auto note = [](const char* field, const std::string& mine, const std::string& theirs) {
    if (mine != theirs) {
      spdlog::info("{}: {} as the checkpoint was trained (not {})", field, theirs, mine);
    }
  };
  note("models.transnet_output", config.models.transnet_output, out.models.transnet_output);
  note("models.featnet_score", config.models.featnet_score, out.models.featnet_score);
  note("models.descriptor_norm", config.models.descriptor_norm, out.models.descriptor_norm);
  note("models.decoder_norm", config.models.decoder_norm, out.models.decoder_norm);
  note("train.match_temperature", fmt::format("{}", config.train.match_temperature),
       fmt::format("{}", out.train.match_temperature));
  return out;
}

StatusOr<PairForward> ForwardPair(ModelBundle& b, const at::Tensor& source,
                                  const at::Tensor& target, bool run_features) {
  if (!source.defined() || !target.defined() || source.dim() != 4 ||
      !source.sizes().equals(target.sizes()) || source.size(1) != 3) {
    return InvalidArgumentError("forward: source and target must both be (B, 3, H, W)");
  }
  PairForward f;
  f.source_input = source;
  f.target_input = target;
  if (b.transnet) {
    f.transformed = b.transnet->forward(target);
    f.target_input = f.transformed;
  } else if (b.colourspace) {
    f.grey = b.colourspace->forward(source, target);
    f.source_input = GreyToFeatNetInput(f.grey.source);
    f.target_input = GreyToFeatNetInput(f.grey.target);
  }
  if (b.featnet && run_features) {
    f.source = b.featnet->forward(f.source_input);
    f.target = b.featnet->forward(f.target_input);
  }
  return f;
}

}  // namespace noctua
