#include "server/coordinator/job_spec.h"

#include <cmath>

#include <fmt/format.h>

#include "core/config/config.h"
#include "core/util/paths.h"

namespace noctua {
namespace {

Status Bad(const char* field, const std::string& what) {
  return InvalidArgumentError(fmt::format("spec.{}: {}", field, what));
}

// Non-negative finite seconds; 0 becomes `fallback`.
Status Seconds(const char* field, double* v, double fallback) {
  if (!std::isfinite(*v) || *v < 0) return Bad(field, fmt::format("must be finite and >= 0 (got {})", *v));
  if (*v == 0) *v = fallback;
  return Status::Ok();
}

bool IsNameChar(char c) {
  return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
         c == '-' || c == '_' || c == '.';
}

// `flag` names the coordinator flag that set `root`, so the refusal says what to change.
Status CheckUnder(const char* field, const std::string& path, const std::string& root,
                  const char* flag) {
  if (root.empty() || path.empty()) return Status::Ok();  // unconfined, or no data (toy models)
  if (path[0] != '/' || !LexicallyInside(path, root)) {
    return PermissionDeniedError(fmt::format(
        "spec.{}: '{}' is not inside {} (this coordinator's {})", field, path, root, flag));
  }
  return Status::Ok();
}

}  // namespace

Status CheckJobPaths(const v1::JobSpec& spec, const JobPathRoots& roots) {
  NOCTUA_RETURN_IF_ERROR(CheckUnder("data_path", spec.data_path(), roots.data, "--data-root"));
  return CheckUnder("checkpoint_dir", spec.checkpoint_dir(), roots.checkpoint,
                    "--checkpoint-root");
}

StatusOr<v1::JobSpec> ValidateJobSpec(const v1::JobSpec& in, JobPlan* plan) {
  v1::JobSpec s = in;
  s.DiscardUnknownFields();  // unbounded otherwise, and journaled with the spec
  using L = JobSpecLimits;
  const auto too_long = [](const char* field, size_t size, size_t limit) {
    return Bad(field, fmt::format("{} bytes, longer than the limit of {}", size, limit));
  };
  if (s.name().size() > L::kName) return too_long("name", s.name().size(), L::kName);
  if (s.model().size() > L::kModel) return too_long("model", s.model().size(), L::kModel);
  if (s.config_json().size() > L::kConfigJson) {
    return too_long("config_json", s.config_json().size(), L::kConfigJson);
  }
  if (s.model_options().size() > L::kModelOptions) {
    return too_long("model_options", s.model_options().size(), L::kModelOptions);
  }
  if (s.data_path().size() > L::kPath) return too_long("data_path", s.data_path().size(), L::kPath);
  if (s.checkpoint_dir().size() > L::kPath) {
    return too_long("checkpoint_dir", s.checkpoint_dir().size(), L::kPath);
  }
  if (s.model().empty()) return Bad("model", "required (a worker model name, e.g. toy-regression)");
  for (char c : s.model()) {
    if (!IsNameChar(c)) return Bad("model", fmt::format("invalid character in '{}'", s.model()));
  }
  StatusOr<NoctuaConfig> config =
      ParseConfig(s.config_json().empty() ? std::string("{}") : s.config_json(), "spec.config_json");
  if (!config.ok()) return config.status();
  if (s.num_samples() <= 0) {
    return Bad("num_samples", fmt::format("must be > 0 (got {})", s.num_samples()));
  }
  if (s.num_samples() > L::kNumSamples) {
    return Bad("num_samples",
               fmt::format("at most {} (got {}): one epoch's assignment of a rank must fit one "
                           "message", L::kNumSamples, s.num_samples()));
  }
  if (config->train.batch_size > s.num_samples()) {
    return InvalidArgumentError(fmt::format(
        "spec.config_json: train.batch_size: {} is larger than spec.num_samples ({})",
        config->train.batch_size, s.num_samples()));
  }
  if (s.micro_batch_size() < 0) return Bad("micro_batch_size", "must be >= 0");
  if (s.min_workers() < 1) return Bad("min_workers", fmt::format("must be >= 1 (got {})", s.min_workers()));
  if (s.max_workers() == 0) s.set_max_workers(s.min_workers());
  if (s.max_workers() < s.min_workers()) {
    return Bad("max_workers", fmt::format("must be >= min_workers ({}), got {}", s.min_workers(),
                                          s.max_workers()));
  }
  if (s.max_workers() > 4096) return Bad("max_workers", "must be <= 4096");
  if (s.checkpoint_dir().empty() || s.checkpoint_dir()[0] != '/') {
    return Bad("checkpoint_dir", "required: an absolute path on storage every worker can reach");
  }
  while (s.checkpoint_dir().size() > 1 && s.checkpoint_dir().back() == '/') {
    s.mutable_checkpoint_dir()->pop_back();
  }
  if (s.checkpoint_every_steps() < 0) return Bad("checkpoint_every_steps", "must be >= 0");
  double v = s.heartbeat_timeout_s();
  NOCTUA_RETURN_IF_ERROR(Seconds("heartbeat_timeout_s", &v, 10.0));
  s.set_heartbeat_timeout_s(v);
  v = s.rendezvous_grace_s();
  NOCTUA_RETURN_IF_ERROR(Seconds("rendezvous_grace_s", &v, 2.0));
  s.set_rendezvous_grace_s(v);
  v = s.collective_timeout_s();
  NOCTUA_RETURN_IF_ERROR(Seconds("collective_timeout_s", &v, 60.0));
  s.set_collective_timeout_s(v);
  v = s.max_wait_s();
  NOCTUA_RETURN_IF_ERROR(Seconds("max_wait_s", &v, 0.0));
  s.set_max_wait_s(v);
  if (s.max_rounds() < 0) return Bad("max_rounds", "must be >= 0");
  if (s.max_rounds() == 0) s.set_max_rounds(100);
  if (s.keep_checkpoints() < 0) return Bad("keep_checkpoints", "must be >= 0");
  if (s.keep_checkpoints() == 0) s.set_keep_checkpoints(2);
  if (s.num_stages() < 0 || s.num_stages() > L::kNumStages) {
    return Bad("num_stages", fmt::format("must be in [0, {}] (got {})", L::kNumStages,
                                         s.num_stages()));
  }
  if (s.num_stages() == 0) s.set_num_stages(1);

  plan->schedule.num_samples = s.num_samples();
  plan->schedule.global_batch = config->train.batch_size;
  plan->schedule.epochs = s.num_stages() * config->train.epochs;
  plan->seed = config->train.seed;
  plan->num_stages = s.num_stages();
  plan->epochs_per_stage = config->train.epochs;
  return s;
}

}  // namespace noctua
