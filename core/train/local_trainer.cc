#include "core/train/local_trainer.h"

#include <algorithm>
#include <chrono>
#include <iterator>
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
#include "core/inference/model_bundle.h"
#include "core/inference/module_state.h"
#include "core/inference/pair_inference.h"
#include "core/models/device_name.h"
#include "core/train/pair_training_model.h"
#include "core/train/training_loop.h"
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
    NOCTUA_ASSIGN_OR_RETURN(std::vector<PoseEstimate> r,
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

bool IsStepStatistic(const std::string& name) {
  return std::find(std::begin(kPairStepStatistics), std::end(kPairStepStatistics), name) !=
         std::end(kPairStepStatistics);
}

nlohmann::json SummaryJson(const PathErrorSummary& s) {
  return {{"pairs", s.pairs},       {"failed", s.failed},
          {"rms_dx", s.rms_dx},     {"rms_dy", s.rms_dy},
          {"rms_dtheta_deg", s.rms_dtheta_deg}, {"mean_inliers", s.mean_inliers},
          {"median_abs_dx", s.median_abs_dx}, {"median_abs_dy", s.median_abs_dy},
          {"median_abs_dtheta_deg", s.median_abs_dtheta_deg}, {"localized", s.localized},
          {"success_rate", s.success_rate}};
}

// Writes checkpoint-latest.ckpt at every checkpoint of a stage, and at its end also the
// stage's result: stage<N>.ckpt, or <method>.ckpt after the last stage.
class LocalCheckpointSink final : public CheckpointSink {
 public:
  LocalCheckpointSink(std::string latest, std::string final_path)
      : latest_(std::move(latest)), final_(std::move(final_path)) {}
  StatusOr<bool> Save(DataParallelModel& model, const CheckpointPoint& at, bool final) override {
    NOCTUA_RETURN_IF_ERROR(model.Save(latest_, at.epoch, at.global_step));
    if (final) NOCTUA_RETURN_IF_ERROR(model.Save(final_, at.epoch, at.global_step));
    return false;
  }

 private:
  std::string latest_, final_;
};

// Sums the step values between progress reports.
struct ProgressWindow {
  std::map<std::string, double> sums;
  int64_t steps = 0, pairs = 0;
  Clock::time_point since = Clock::now();
};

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
  NOCTUA_RETURN_IF_ERROR(config.Validate());
  NOCTUA_RETURN_IF_ERROR(ParseDevice(opt.device).status());
  NOCTUA_ASSIGN_OR_RETURN(CameraMounting mount, config.camera.Mounting());

  // Data: the validation pairs are the last of the train split, never trained on.
  NOCTUA_ASSIGN_OR_RETURN(std::string manifest_text, ReadFileToString(opt.manifest));
  NOCTUA_ASSIGN_OR_RETURN(Manifest manifest, ParseManifest(manifest_text, opt.manifest));
  const std::string manifest_hash = Sha256Hex(manifest_text);
  NOCTUA_ASSIGN_OR_RETURN(UtiasDataset dataset, ReadUtiasDataset(opt.data_dir));
  NOCTUA_RETURN_IF_ERROR(CheckManifestMatches(manifest, dataset));
  const size_t n_val = std::min<size_t>(static_cast<size_t>(std::max(0, opt.validation_pairs)),
                                        manifest.train.size() / 2);
  if (manifest.train.size() - n_val == 0) {
    return InvalidArgumentError(fmt::format("{}: no training pairs", opt.manifest));
  }
  std::unique_ptr<PairLoader> val_loader;
  if (n_val > 0) {
    const std::vector<Sample> validation(manifest.train.end() - static_cast<std::ptrdiff_t>(n_val),
                                         manifest.train.end());
    LoaderOptions vo = config.data.loader;
    vo.shuffle = false;
    vo.batch_size = config.train.batch_size;
    NOCTUA_ASSIGN_OR_RETURN(val_loader,
                            PairLoader::Create(dataset, validation, vo, config.data.sgbm));
  }

  // Where to start: a resume checkpoint names its stage; transnet-after-featnet with a
  // pretrained FeatNet starts at stage 1 (that FeatNet is stage 0's result).
  const std::string latest = opt.out_dir + "/checkpoint-latest.ckpt";
  const std::string resume_path =
      opt.resume == "auto" ? (PathExists(latest) ? latest : "") : opt.resume;
  int first_stage = 0;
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
    if (ck.meta.stage < 0 || ck.meta.stage >= info.num_stages) {
      return InvalidArgumentError(fmt::format("--resume {}: stage {} of a {}-stage method",
                                              resume_path, ck.meta.stage, info.num_stages));
    }
    first_stage = static_cast<int>(ck.meta.stage);
  } else if (!opt.pretrained_featnet.empty() && info.num_stages > 1 &&
             info.stages[0].train_featnet && !info.stages[0].train_transform) {
    first_stage = 1;
    spdlog::info("{}: stage 1/{} (FeatNet) taken from --pretrained-featnet", info.name,
                 info.num_stages);
  }
  NOCTUA_RETURN_IF_ERROR(MakeDirectories(opt.out_dir).WithContext("--out"));
  TrainLog log(opt.out_dir + "/train_log.jsonl");
  if (!log.ok()) return InternalError(fmt::format("{}: cannot write train_log.jsonl", opt.out_dir));

  std::string previous_stage;  // the checkpoint the next stage starts from
  for (int stage = first_stage; stage < info.num_stages; ++stage) {
    const bool resuming = stage == first_stage && !resume_path.empty();
    PairTrainingModelOptions mo;
    mo.data_dir = opt.data_dir;
    mo.manifest = opt.manifest;
    mo.pretrained_featnet = opt.pretrained_featnet;
    mo.init_checkpoint = resuming ? resume_path : previous_stage;
    mo.stage = stage;
    mo.device = opt.device;
    mo.seed = config.train.seed;
    mo.holdout_last = static_cast<int64_t>(n_val);
    mo.checkpoint_note = "noctua train --local";
    NOCTUA_ASSIGN_OR_RETURN(std::unique_ptr<PairTrainingModel> model,
                            CreatePairTrainingModel(method, config, mo));
    if (stage == first_stage && !model->bundle().vgg.from_file) {
      spdlog::warn("no VGG16 ImageNet weights (models.vgg.weights): using the fallback of "
                   "docs/models.md, VGG16, {}", model->bundle().vgg.Describe());
    }
    TrainingLoopOptions lo;
    if (resuming) {
      NOCTUA_RETURN_IF_ERROR(model->Load(resume_path, &lo.start_epoch, &lo.start_global_step));
      spdlog::info("resuming {} from {} (stage {}, epoch {}, step {})", info.name, resume_path,
                   stage, lo.start_epoch, lo.start_global_step);
    }
    const TrainSchedule schedule{model->num_samples(), config.train.batch_size,
                                 config.train.epochs};
    lo.epochs = schedule.epochs;
    lo.steps_per_epoch = schedule.steps_per_epoch();
    lo.stop_after = opt.max_steps;
    lo.checkpoint_every = opt.checkpoint_every;
    lo.max_seconds = opt.max_seconds;
    const int64_t planned = opt.max_steps > 0 ? std::min(opt.max_steps, schedule.total_steps())
                                              : schedule.total_steps();
    spdlog::info("{} stage {}/{}: {} steps ({} epochs of {} batches of {} pairs)", info.name,
                 stage + 1, info.num_stages, planned, (planned + lo.steps_per_epoch - 1) /
                 lo.steps_per_epoch, lo.steps_per_epoch, config.train.batch_size);

    const auto t_start = Clock::now();
    const int64_t step_at_start = lo.start_global_step;
    ProgressWindow window;
    auto validate = [&](int64_t epoch, int64_t step) -> Status {
      NOCTUA_ASSIGN_OR_RETURN(PathErrorSummary v,
                              Validate(model->bundle(), *val_loader, config, mount));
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
      return Status::Ok();
    };
    lo.on_step = [&](const StepRecord& r) -> Status {
      const auto value = [&r](const char* name) {
        auto it = r.values.find(name);
        return it == r.values.end() ? 0.0 : it->second;
      };
      nlohmann::json rec = {{"stage", stage},
                            {"epoch", r.epoch},
                            {"step", r.global_step},
                            {"seconds", Seconds(t_start, Clock::now())},
                            {"total", value("total")},
                            {"usable_pairs", std::llround(value("usable") *
                                                          static_cast<double>(r.pairs))},
                            {"inliers", value("inliers")},
                            {"supervised", value("supervised")}};
      for (const auto& [k, v] : r.values) {
        if (!IsStepStatistic(k)) rec[k] = v;
      }
      log.Write(rec);
      for (const auto& [k, v] : r.values) window.sums[k] += v;
      ++window.steps;
      window.pairs += r.pairs;
      const auto now = Clock::now();
      const bool last = r.global_step == planned ||
                        (opt.max_seconds > 0 && r.seconds >= opt.max_seconds);
      if (Seconds(window.since, now) >= opt.log_every_s || last) {
        TrainProgress p;
        p.stage = stage;
        p.num_stages = info.num_stages;
        p.epoch = r.epoch;
        p.epochs = (planned + lo.steps_per_epoch - 1) / lo.steps_per_epoch;
        p.step = r.global_step;
        p.steps_total = planned;
        const double n = static_cast<double>(window.steps);
        for (const auto& [k, v] : window.sums) {
          if (k == "total") {
            p.total_loss = v / n;
          } else if (!IsStepStatistic(k)) {
            p.losses[k] = v / n;
          }
        }
        p.pairs_per_second = static_cast<double>(window.pairs) / Seconds(window.since, now);
        const double steps_per_s = static_cast<double>(r.global_step - step_at_start) /
                                   std::max(1e-9, Seconds(t_start, now));
        p.eta_seconds = static_cast<double>(planned - r.global_step) / std::max(1e-9, steps_per_s);
        if (progress) progress(p);
        window = ProgressWindow{};
      }
      if (val_loader && ((opt.validate_every > 0 && r.global_step % opt.validate_every == 0) ||
                         (opt.validate_every == 0 && r.epoch_end))) {
        NOCTUA_RETURN_IF_ERROR(validate(r.epoch, r.global_step));
      }
      return Status::Ok();
    };

    const bool last_stage = stage + 1 == info.num_stages;
    const std::string result_path =
        opt.out_dir + (last_stage ? "/" + std::string(info.name) + ".ckpt"
                                  : fmt::format("/stage{}.ckpt", stage));
    LocalCheckpointSink sink(latest, result_path);
    ScheduleStepPlan plan(schedule, config.train.seed, /*world_size=*/1, /*rank=*/0,
                          /*micro_batch_size=*/0);
    Collective one_process;
    if (lo.start_global_step >= planned) {
      // A resumed stage that was already complete: (re)write its result.
      NOCTUA_RETURN_IF_ERROR(model->Save(result_path, lo.start_epoch, lo.start_global_step));
    } else {
      const TrainingLoopResult r = RunTrainingLoop(*model, plan, one_process, sink, lo);
      if (r.end == TrainingLoopResult::End::kFailed) return r.status;
      if (r.end == TrainingLoopResult::End::kOutOfTime) {
        spdlog::info("{} stage {}/{}: time budget of {} s spent after {} steps", info.name,
                     stage + 1, info.num_stages, opt.max_seconds, r.global_step);
      }
    }
    if (last_stage) {
      spdlog::info("{}: final checkpoint {}", info.name, result_path);
      return result_path;
    }
    previous_stage = result_path;  // the next stage starts from these networks, fresh Adam
  }
  return InternalError("training ended without a final stage");
}

}  // namespace noctua
