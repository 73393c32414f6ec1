#include "core/train/local_trainer.h"

#include <chrono>
#include <cmath>
#include <fstream>
#include <optional>

#include <ATen/ATen.h>
#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include "core/data/loader.h"
#include "core/data/manifest.h"
#include "core/data/sha256.h"
#include "core/data/utias_layout.h"
#include "core/models/device_name.h"
#include "core/train/model_bundle.h"
#include "core/train/module_state.h"
#include "core/train/pair_inference.h"
#include "core/train/training_step.h"
#include "core/util/files.h"
#include "core/util/json_fields.h"

namespace noctua {
namespace {

using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

// Appends JSON lines to the training log.
class TrainLog {
 public:
  explicit TrainLog(const std::string& path) : out_(path, std::ios::app) {}
  bool ok() const { return static_cast<bool>(out_); }
  void Write(const nlohmann::json& j) {
    out_ << j.dump() << "\n";
    out_.flush();
  }

 private:
  std::ofstream out_;
};

// Localizes every validation pair with RANSAC and summarises the path errors.
StatusOr<PathErrorSummary> Validate(ModelBundle& bundle, PairLoader& loader,
                                    const NoctuaConfig& config, const CameraMounting& mount) {
  PathErrorAccumulator acc;
  loader.StartEpoch(0);
  while (true) {
    NOCTUA_ASSIGN_OR_RETURN(std::optional<PairBatch> batch, loader.Next());
    if (!batch) break;
    PairInferenceInputs in;
    in.source_left = batch->source_left;
    in.target_left = batch->target_left;
    in.source_disparity = batch->source_disparity;
    in.target_disparity = batch->target_disparity;
    NOCTUA_ASSIGN_OR_RETURN(in.calibration, BatchCalibration(batch->calibration));
    NOCTUA_ASSIGN_OR_RETURN(std::vector<PairInference> r,
                            InferPairs(bundle, in, config, config.ransac));
    for (size_t i = 0; i < r.size(); ++i) {
      if (!r[i].localized()) {
        acc.AddFailure(r[i].inliers);
        continue;
      }
      acc.AddLocalized(ComputePathError(mount.ToVehicle(r[i].T_target_source),
                                        mount.ToVehicle(batch->samples[i].T_ts)),
                       r[i].inliers);
    }
  }
  return acc.Summary();
}

nlohmann::json SummaryJson(const PathErrorSummary& s) {
  return {{"pairs", s.pairs},       {"failed", s.failed},
          {"rms_dx", s.rms_dx},     {"rms_dy", s.rms_dy},
          {"rms_dtheta_deg", s.rms_dtheta_deg}, {"mean_inliers", s.mean_inliers},
          {"median_abs_dx", s.median_abs_dx}, {"median_abs_dy", s.median_abs_dy},
          {"median_abs_dtheta_deg", s.median_abs_dtheta_deg}, {"localized", s.localized},
          {"success_rate", s.success_rate}};
}

}  // namespace

StatusOr<std::string> TrainLocal(Method method, const NoctuaConfig& config_in,
                                 const LocalTrainOptions& opt, const TrainProgressFn& progress) {
  const MethodInfo& info = GetMethodInfo(method);
  if (!info.trained()) {
    return InvalidArgumentError(fmt::format("method {} has nothing to train", info.name));
  }
  if (info.needs_pretrained_featnet && opt.pretrained_featnet.empty()) {
    return InvalidArgumentError(fmt::format(
        "method {} trains in front of a pretrained FeatNet: pass --pretrained-featnet "
        "(a checkpoint of `noctua train --method featnet`)",
        info.name));
  }
  if (opt.out_dir.empty()) return InvalidArgumentError("--out: an output directory is required");
  if (!std::isfinite(opt.max_seconds) || opt.max_seconds < 0) {
    return InvalidArgumentError(
        fmt::format("--max-seconds: {} is not a budget (>= 0 seconds; 0: none)", opt.max_seconds));
  }
  if (opt.max_steps < 0) {
    return InvalidArgumentError(fmt::format("--max-steps: {} is negative", opt.max_steps));
  }
  NoctuaConfig config = config_in;
  config.data.loader.batch_size = config.train.batch_size;  // one loader batch = one step
  config.data.loader.seed = config.train.seed;
  NOCTUA_RETURN_IF_ERROR(config.Validate());
  NOCTUA_ASSIGN_OR_RETURN(at::Device device, ParseDevice(opt.device));
  NOCTUA_ASSIGN_OR_RETURN(CameraMounting mount, config.camera.Mounting());
  NOCTUA_RETURN_IF_ERROR(MakeDirectories(opt.out_dir).WithContext("--out"));

  // Data.
  NOCTUA_ASSIGN_OR_RETURN(std::string manifest_text, ReadFileToString(opt.manifest));
  NOCTUA_ASSIGN_OR_RETURN(Manifest manifest, ParseManifest(manifest_text, opt.manifest));
  const std::string manifest_hash = Sha256Hex(manifest_text);
  NOCTUA_ASSIGN_OR_RETURN(UtiasDataset dataset, ReadUtiasDataset(opt.data_dir));
  NOCTUA_RETURN_IF_ERROR(CheckManifestMatches(manifest, dataset));
  std::vector<Sample> train = manifest.train;
  std::vector<Sample> validation;
  const size_t n_val = std::min<size_t>(static_cast<size_t>(std::max(0, opt.validation_pairs)),
                                        train.size() / 2);
  validation.assign(train.end() - static_cast<std::ptrdiff_t>(n_val), train.end());
  train.resize(train.size() - n_val);
  if (train.empty()) return InvalidArgumentError(fmt::format("{}: no training pairs", opt.manifest));
  NOCTUA_ASSIGN_OR_RETURN(std::unique_ptr<PairLoader> loader,
                          PairLoader::Create(dataset, train, config.data.loader, config.data.sgbm));
  std::unique_ptr<PairLoader> val_loader;
  if (!validation.empty()) {
    LoaderOptions vo = config.data.loader;
    vo.shuffle = false;
    NOCTUA_ASSIGN_OR_RETURN(val_loader,
                            PairLoader::Create(dataset, validation, vo, config.data.sgbm));
  }

  // Model, and where to start.
  NOCTUA_ASSIGN_OR_RETURN(ModelBundle bundle,
                          CreateModelBundle(method, config, device, /*for_training=*/true,
                                            static_cast<uint64_t>(config.train.seed)));
  if (!bundle.vgg.from_file) {
    spdlog::warn("no VGG16 ImageNet weights (models.vgg.weights): using the fallback of "
                 "docs/models.md, VGG16, {}", bundle.vgg.Describe());
  }
  if (!opt.pretrained_featnet.empty()) {
    NOCTUA_RETURN_IF_ERROR(LoadPretrainedFeatNet(opt.pretrained_featnet, &bundle));
    spdlog::info("FeatNet from {}", opt.pretrained_featnet);
  }
  const std::string latest = opt.out_dir + "/checkpoint-latest.ckpt";
  std::optional<Checkpoint> resume;
  std::string resume_path = opt.resume == "auto" ? (PathExists(latest) ? latest : "") : opt.resume;
  if (!resume_path.empty()) {
    NOCTUA_ASSIGN_OR_RETURN(Checkpoint ck, ReadCheckpoint(resume_path));
    if (ck.meta.method != info.name) {
      return InvalidArgumentError(fmt::format("--resume {}: a {} checkpoint, not {}", resume_path,
                                              ck.meta.method, info.name));
    }
    if (ck.meta.manifest_hash != manifest_hash) {
      return InvalidArgumentError(fmt::format(
          "--resume {}: trained on another manifest (hash {} vs {})", resume_path,
          ck.meta.manifest_hash.substr(0, 12), manifest_hash.substr(0, 12)));
    }
    NOCTUA_RETURN_IF_ERROR(LoadBundle(ck, &bundle).WithContext(resume_path));
    resume = std::move(ck);
    spdlog::info("resuming {} from {} (stage {}, epoch {}, step {})", info.name, resume_path,
                 resume->meta.stage, resume->meta.epoch, resume->meta.step);
  }

  TrainLog log(opt.out_dir + "/train_log.jsonl");
  if (!log.ok()) return InternalError(fmt::format("{}: cannot write train_log.jsonl", opt.out_dir));
  const std::string config_json = WriteJsonFields(config);
  const int64_t per_epoch = loader->batches_per_epoch();
  auto save = [&](const std::string& path, int stage, int64_t epoch, int64_t step,
                  StageTrainer& trainer) -> Status {
    Checkpoint ck;
    ck.meta.method = std::string(info.name);
    ck.meta.stage = stage;
    ck.meta.epoch = epoch;
    ck.meta.step = step;
    ck.meta.config_json = config_json;
    ck.meta.manifest_hash = manifest_hash;
    ck.meta.note = fmt::format("noctua train --local; vgg16: {}", bundle.vgg.Describe());
    SaveBundle(bundle, &ck);
    SaveAdamState(trainer.optimizer(), "adam", &ck);
    return WriteCheckpoint(path, ck);
  };

  // A multi-stage method whose first stage trains only FeatNet (transnet-after-featnet) starts
  // from a given pretrained FeatNet at its next stage: that FeatNet is the first stage's result.
  int first_stage = resume ? static_cast<int>(resume->meta.stage) : 0;
  if (!resume && !opt.pretrained_featnet.empty() && info.num_stages > 1 &&
      info.stages[0].train_featnet && !info.stages[0].train_transform) {
    first_stage = 1;
    spdlog::info("{}: stage 1/{} (FeatNet) taken from --pretrained-featnet", info.name,
                 info.num_stages);
  }
  for (int stage = first_stage; stage < info.num_stages; ++stage) {
    NOCTUA_ASSIGN_OR_RETURN(std::unique_ptr<StageTrainer> trainer,
                            StageTrainer::Create(&bundle, stage, config));
    int64_t step = 0, start_epoch = 0;
    if (resume && stage == first_stage) {
      NOCTUA_RETURN_IF_ERROR(LoadAdamState("adam", *resume, &trainer->optimizer()));
      step = resume->meta.step;
      start_epoch = resume->meta.epoch;
    }
    const int64_t planned = opt.max_steps > 0
                                ? std::min(opt.max_steps, config.train.epochs * per_epoch)
                                : config.train.epochs * per_epoch;
    const int64_t epochs = (planned + per_epoch - 1) / per_epoch;
    spdlog::info("{} stage {}/{}: {} steps ({} epochs of {} batches of {} pairs)", info.name,
                 stage + 1, info.num_stages, planned, epochs, per_epoch,
                 config.train.batch_size);

    auto t_start = Clock::now(), t_report = t_start;
    bool out_of_time = false;
    int64_t pairs_since = 0, steps_since = 0, step_at_start = step;
    std::map<std::string, double> sums;
    double total_sum = 0;
    for (int64_t epoch = start_epoch; epoch < epochs && step < planned && !out_of_time; ++epoch) {
      loader->StartEpoch(epoch);
      // A mid-epoch resume skips the batches already trained on (the order is seeded).
      for (int64_t skip = step - epoch * per_epoch; skip > 0; --skip) {
        NOCTUA_ASSIGN_OR_RETURN(std::optional<PairBatch> b, loader->Next());
        if (!b) break;
      }
      const bool pose_on = epoch >= config.train.keypoint_only_epochs;
      while (step < planned && !out_of_time) {
        NOCTUA_ASSIGN_OR_RETURN(std::optional<PairBatch> batch, loader->Next());
        if (!batch) break;
        trainer->ZeroGrad();
        NOCTUA_ASSIGN_OR_RETURN(StepLosses l, trainer->ForwardBackward(*batch, pose_on));
        if (l.has_gradient) trainer->Step();
        ++step;
        ++steps_since;
        pairs_since += l.pairs;
        for (const auto& [k, v] : l.terms) sums[k] += v;
        total_sum += l.total;
        const double elapsed = Seconds(t_start, Clock::now());
        out_of_time = opt.max_seconds > 0 && elapsed >= opt.max_seconds;
        nlohmann::json rec = {{"stage", stage},
                              {"epoch", epoch},
                              {"step", step},
                              {"seconds", elapsed},
                              {"total", l.total},
                              {"usable_pairs", l.usable_pairs},
                              {"inliers", l.mean_inliers},
                              {"supervised", l.mean_supervised}};
        for (const auto& [k, v] : l.terms) rec[k] = v;
        log.Write(rec);

        const auto now = Clock::now();
        if (Seconds(t_report, now) >= opt.log_every_s || step == planned || out_of_time) {
          TrainProgress p;
          p.stage = stage;
          p.num_stages = info.num_stages;
          p.epoch = epoch;
          p.epochs = epochs;
          p.step = step;
          p.steps_total = planned;
          for (const auto& [k, v] : sums) p.losses[k] = v / static_cast<double>(steps_since);
          p.total_loss = total_sum / static_cast<double>(steps_since);
          p.pairs_per_second = static_cast<double>(pairs_since) / Seconds(t_report, now);
          const double steps_per_s =
              static_cast<double>(step - step_at_start) / std::max(1e-9, Seconds(t_start, now));
          p.eta_seconds = static_cast<double>(planned - step) / std::max(1e-9, steps_per_s);
          if (progress) progress(p);
          sums.clear();
          total_sum = 0;
          steps_since = pairs_since = 0;
          t_report = now;
        }
        if (opt.checkpoint_every > 0 && step % opt.checkpoint_every == 0) {
          NOCTUA_RETURN_IF_ERROR(save(latest, stage, step / per_epoch, step, *trainer));
        }
        if (val_loader && opt.validate_every > 0 && step % opt.validate_every == 0) {
          NOCTUA_ASSIGN_OR_RETURN(PathErrorSummary v, Validate(bundle, *val_loader, config, mount));
          TrainProgress p;
          p.stage = stage;
          p.step = step;
          p.validation = true;
          p.validation_summary = v;
          if (progress) progress(p);
          log.Write({{"stage", stage},
                     {"step", step},
                     {"seconds", Seconds(t_start, Clock::now())},
                     {"validation", SummaryJson(v)}});
        }
      }
      // An epoch cut short by the time budget is not complete.
      NOCTUA_RETURN_IF_ERROR(
          save(latest, stage, out_of_time ? step / per_epoch : epoch + 1, step, *trainer));
      if (val_loader && opt.validate_every == 0) {
        NOCTUA_ASSIGN_OR_RETURN(PathErrorSummary v, Validate(bundle, *val_loader, config, mount));
        TrainProgress p;
        p.stage = stage;
        p.epoch = epoch;
        p.step = step;
        p.validation = true;
        p.validation_summary = v;
        if (progress) progress(p);
        log.Write({{"stage", stage},
                   {"epoch", epoch},
                   {"step", step},
                   {"seconds", Seconds(t_start, Clock::now())},
                   {"validation", SummaryJson(v)}});
      }
    }
    if (out_of_time) {
      spdlog::info("{} stage {}/{}: time budget of {} s spent after {} steps", info.name,
                   stage + 1, info.num_stages, opt.max_seconds, step);
    }
    if (stage + 1 < info.num_stages) {
      // The next stage starts from this one's networks, with a fresh optimiser.
      resume.reset();
      NOCTUA_RETURN_IF_ERROR(save(opt.out_dir + fmt::format("/stage{}.ckpt", stage), stage, epochs,
                                  step, *trainer));
    } else {
      const std::string final_path = opt.out_dir + "/" + std::string(info.name) + ".ckpt";
      NOCTUA_RETURN_IF_ERROR(save(final_path, stage, epochs, step, *trainer));
      spdlog::info("{}: final checkpoint {}", info.name, final_path);
      return final_path;
    }
  }
  return InternalError("training ended without a final stage");
}

}  // namespace noctua
