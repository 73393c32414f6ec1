#include "client/train_command.h"

#include <cstdio>
#include <memory>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "core/models/method_registry.h"
#include "core/train/local_trainer.h"

namespace noctua {
namespace {

struct TrainFlags {
  bool local = false;
  std::string method = "joint";
  std::string data;
  std::string manifest;
  LocalTrainOptions options;
};

std::string FormatDuration(double s) {
  if (!(s >= 0) || s > 1e8) return "?";
  const int64_t t = static_cast<int64_t>(s + 0.5);
  return t >= 3600 ? fmt::format("{}h{:02}m", t / 3600, (t / 60) % 60)
                   : fmt::format("{}m{:02}s", t / 60, t % 60);
}

void PrintProgress(const TrainProgress& p) {
  if (p.validation) {
    const PathErrorSummary& v = p.validation_summary;
    std::printf("  validation @ step %lld: dx %.3f m  dy %.3f m  dth %.2f deg  inliers %.1f  "
                "success %.1f%%  failed %lld/%lld\n",
                static_cast<long long>(p.step), v.rms_dx, v.rms_dy, v.rms_dtheta_deg,
                v.mean_inliers, 100 * v.success_rate, static_cast<long long>(v.failed),
                static_cast<long long>(v.pairs));
  } else {
    std::string terms;
    for (const auto& [k, v] : p.losses) terms += fmt::format(" {} {:.4g}", k, v);
    std::printf("stage %d/%d epoch %lld/%lld step %lld/%lld | loss %.4g |%s | %.2f pairs/s | "
                "ETA %s\n",
                p.stage + 1, p.num_stages, static_cast<long long>(p.epoch + 1),
                static_cast<long long>(p.epochs), static_cast<long long>(p.step),
                static_cast<long long>(p.steps_total), p.total_loss, terms.c_str(),
                p.pairs_per_second, FormatDuration(p.eta_seconds).c_str());
  }
  std::fflush(stdout);
}

int RunTrain(const CommonFlags& common, TrainFlags flags) {
  StatusOr<NoctuaConfig> config = SetUpProcess(common, "noctua");
  if (!config.ok()) return ReportFatal("noctua train", config.status());
  if (!flags.local) {
    return ReportFatal("noctua train",
                       InvalidArgumentError("--local is required here; cluster jobs are "
                                            "submitted with `noctua job submit`"));
  }
  StatusOr<Method> method = ParseMethod(flags.method);
  if (!method.ok()) return ReportFatal("noctua train", method.status().WithContext("--method"));
  flags.options.data_dir = flags.data.empty() ? config->data.root : flags.data;
  flags.options.manifest = flags.manifest;
  if (flags.options.data_dir.empty() || flags.options.manifest.empty()) {
    return ReportFatal("noctua train", InvalidArgumentError("--data and --manifest are required"));
  }
  StatusOr<std::string> out = TrainLocal(*method, *config, flags.options, PrintProgress);
  if (!out.ok()) return ReportFatal("noctua train", out.status());
  std::printf("trained %s: %s\n", flags.method.c_str(), out->c_str());
  return 0;
}

}  // namespace

void AddTrainCommand(CLI::App* app, const CommonFlags* common, std::function<int()>* run) {
  auto f = std::make_shared<TrainFlags>();
  CLI::App* cmd = app->add_subcommand("train", "Train a method (--local: in this process)");
  cmd->add_flag("--local", f->local, "Train in this process (the single-process harness)");
  cmd->add_option("--method", f->method, "Method to train: " + MethodNamesForHelp())
      ->capture_default_str();
  cmd->add_option("--data", f->data, "Dataset root in the UTIAS layout (default: data.root)");
  cmd->add_option("--manifest", f->manifest, "Manifest of train/test pairs (noctua data manifest)");
  cmd->add_option("--out", f->options.out_dir, "Output directory for checkpoints and the log")
      ->required();
  cmd->add_option("--resume", f->options.resume,
                  "Checkpoint to continue from; 'auto' = the latest in --out");
  cmd->add_option("--pretrained-featnet", f->options.pretrained_featnet,
                  "Checkpoint of a trained featnet (transnet and colourspace methods; "
                  "transnet-after-featnet then skips its FeatNet stage)");
  cmd->add_option("--device", f->options.device, "cpu, cuda or cuda:N")->capture_default_str();
  cmd->add_option("--max-steps", f->options.max_steps,
                  "Optimiser steps per stage (0: train.epochs full epochs)")
      ->capture_default_str();
  cmd->add_option("--max-seconds", f->options.max_seconds,
                  "Wall-clock budget per stage: stop after the step that passes it and write "
                  "the final checkpoint (0: no budget)")
      ->capture_default_str();
  cmd->add_option("--checkpoint-every", f->options.checkpoint_every,
                  "Steps between checkpoints")
      ->capture_default_str();
  cmd->add_option("--validate-every", f->options.validate_every,
                  "Steps between validations (0: at each epoch end)")
      ->capture_default_str();
  cmd->add_option("--validation-pairs", f->options.validation_pairs,
                  "Pairs held out of the train split for validation")
      ->capture_default_str();
  cmd->add_option("--log-every", f->options.log_every_s, "Seconds between progress lines")
      ->capture_default_str();
  cmd->callback([common, f, run] { *run = [common, f] { return RunTrain(*common, *f); }; });
}

}  // namespace noctua
