#include "client/eval_command.h"

#include <cstdio>
#include <map>
#include <memory>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#ifdef NOCTUA_HAVE_LOCALIZE_COMMAND
#include "client/remote_localizer.h"
#include "client/rpc_flags.h"
#endif
#include "core/data/manifest.h"
#include "core/data/utias_layout.h"
#include "core/localize/evaluation.h"
#include "core/localize/localizer.h"
#include "core/models/method_registry.h"
#include "core/util/files.h"

namespace noctua {
namespace {

struct EvalFlags {
  std::string data;
  std::string manifest;
  std::string methods = "featnet";
  std::vector<std::string> checkpoints;  // "path" or "method=path"
  std::string checkpoint_dir;            // <dir>/<method>.ckpt
  std::string json;
  std::string device = "cpu";
  bool by_darkness = true;
  EvalOptions options;
#ifdef NOCTUA_HAVE_LOCALIZE_COMMAND
  RpcFlags rpc;  // --server: evaluate the method a noctua-localizer serves, through the RPC
#endif
};

StatusOr<std::string> CheckpointFor(const MethodInfo& info, const EvalFlags& f,
                                    int learned_methods);

// The localizer that evaluates `info`: a RemoteLocalizer with --server (which must serve
// that method), else one built here from its checkpoint.
StatusOr<std::unique_ptr<Localizer>> MakeLocalizer(const MethodInfo& info, const EvalFlags& f,
                                                   const NoctuaConfig& config,
                                                   int learned_methods) {
#ifdef NOCTUA_HAVE_LOCALIZE_COMMAND
  if (!f.rpc.server.empty()) {
    RemoteLocalizerOptions options;
    NOCTUA_ASSIGN_OR_RETURN(options.rpc, ToRpcClientOptions(f.rpc));
    options.wait_for_serving_s = f.rpc.wait_s;
    NOCTUA_ASSIGN_OR_RETURN(std::unique_ptr<RemoteLocalizer> remote,
                            RemoteLocalizer::Connect(options));
    if (remote->method() != info.name) {
      return InvalidArgumentError(fmt::format("--server {} serves {}, not {} (--method)",
                                              f.rpc.server, remote->method(), info.name));
    }
    return std::unique_ptr<Localizer>(std::move(remote));
  }
#endif
  NOCTUA_ASSIGN_OR_RETURN(std::string ck, CheckpointFor(info, f, learned_methods));
  LocalizerSpec spec;
  spec.method = std::string(info.name);
  spec.checkpoint = ck;
  spec.device = f.device;
  return CreateLocalizer(spec, config);
}

// The checkpoint for `method`, from --checkpoint method=path, a lone --checkpoint path, or
// --checkpoint-dir. Empty for classical methods.
StatusOr<std::string> CheckpointFor(const MethodInfo& info, const EvalFlags& f,
                                    int learned_methods) {
  if (!info.trained()) return std::string();
  for (const std::string& c : f.checkpoints) {
    const size_t eq = c.find('=');
    if (eq != std::string::npos && c.substr(0, eq) == info.name) return c.substr(eq + 1);
  }
  for (const std::string& c : f.checkpoints) {
    if (c.find('=') == std::string::npos && learned_methods == 1) return c;
  }
  if (!f.checkpoint_dir.empty()) {
    const std::string p = f.checkpoint_dir + "/" + std::string(info.name) + ".ckpt";
    if (PathExists(p)) return p;
  }
  return InvalidArgumentError(fmt::format(
      "method {} needs a checkpoint: --checkpoint {}=FILE or --checkpoint-dir DIR", info.name,
      info.name));
}

int RunEval(const CommonFlags& common, const EvalFlags& f) {
  StatusOr<NoctuaConfig> config = SetUpProcess(common, "noctua");
  if (!config.ok()) return ReportFatal("noctua eval", config.status());
  StatusOr<std::vector<Method>> methods = ParseMethodList(f.methods);
  if (!methods.ok()) return ReportFatal("noctua eval", methods.status().WithContext("--method"));
  const std::string data = f.data.empty() ? config->data.root : f.data;
  if (data.empty() || f.manifest.empty()) {
    return ReportFatal("noctua eval", InvalidArgumentError("--data and --manifest are required"));
  }
  StatusOr<UtiasDataset> dataset = ReadUtiasDataset(data);
  if (!dataset.ok()) return ReportFatal("noctua eval", dataset.status());
  StatusOr<Manifest> manifest = ReadManifest(f.manifest);
  if (!manifest.ok()) return ReportFatal("noctua eval", manifest.status());
  if (Status s = CheckManifestMatches(*manifest, *dataset); !s.ok()) {
    return ReportFatal("noctua eval", s);
  }
  int learned = 0;
  for (Method m : *methods) learned += GetMethodInfo(m).trained() ? 1 : 0;
#ifdef NOCTUA_HAVE_LOCALIZE_COMMAND
  if (!f.rpc.server.empty() && methods->size() != 1) {
    return ReportFatal("noctua eval", InvalidArgumentError(
        "--method: with --server, name the one method the server serves"));
  }
#endif

  std::vector<MethodEvaluation> results;
  for (Method m : *methods) {
    const MethodInfo& info = GetMethodInfo(m);
    StatusOr<std::unique_ptr<Localizer>> loc = MakeLocalizer(info, f, *config, learned);
    if (!loc.ok()) return ReportFatal("noctua eval", loc.status());
    spdlog::info("evaluating {} ({}) on {} test pairs", info.name, (*loc)->model_version(),
                 f.options.max_pairs > 0
                     ? std::min<int64_t>(f.options.max_pairs,
                                         static_cast<int64_t>(manifest->test.size()))
                     : static_cast<int64_t>(manifest->test.size()));
    int64_t last_pct = -1;
    StatusOr<MethodEvaluation> e = Evaluate(
        **loc, *dataset, manifest->test, *config, f.options, [&](int64_t done, int64_t total) {
          const int64_t pct = 100 * done / std::max<int64_t>(1, total);
          if (pct / 10 != last_pct / 10 || done == total) {
            spdlog::info("  {}: {}/{} pairs", info.name, done, total);
            last_pct = pct;
          }
        });
    if (!e.ok()) return ReportFatal("noctua eval", e.status().WithContext(info.name));
    spdlog::info("  {}: {:.1f} ms a pair: {}", info.name, e->mean_ms, FormatPhases(e->mean_phases));
    results.push_back(std::move(*e));
  }
  std::fputs(FormatEvaluationTable(results, f.by_darkness).c_str(), stdout);
  if (!f.json.empty()) {
    if (Status s = WriteFileAtomic(f.json, EvaluationsToJson(results)); !s.ok()) {
      return ReportFatal("noctua eval", s.WithContext("--json"));
    }
  }
  return 0;
}

}  // namespace

void AddEvalCommand(CLI::App* app, const CommonFlags* common, std::function<int()>* run) {
  auto f = std::make_shared<EvalFlags>();
  CLI::App* cmd = app->add_subcommand(
      "eval", "Evaluate methods on a manifest's test pairs (the paper's Table 1 columns)");
  cmd->add_option("--data", f->data, "Dataset root in the UTIAS layout (default: data.root)");
  cmd->add_option("--manifest", f->manifest, "Manifest whose test split is evaluated");
  cmd->add_option("--method", f->methods,
                  "Comma-separated methods, or 'all': " + MethodNamesForHelp())
      ->capture_default_str();
  cmd->add_option("--checkpoint", f->checkpoints,
                  "Checkpoint FILE (one learned method) or METHOD=FILE (repeatable)");
  cmd->add_option("--checkpoint-dir", f->checkpoint_dir,
                  "Directory with <method>.ckpt files (as noctua train writes them)");
  cmd->add_option("--json", f->json, "Also write every result, per pair, as JSON to this file");
  cmd->add_option("--device", f->device, "cpu, cuda or cuda:N")->capture_default_str();
  cmd->add_option("--max-pairs", f->options.max_pairs, "Evaluate at most this many pairs (0: all)")
      ->capture_default_str();
  cmd->add_flag("--no-darkness{false}", f->by_darkness, "Omit the rows split by darkness");
#ifdef NOCTUA_HAVE_LOCALIZE_COMMAND
  AddRpcFlags(cmd, "HOST:PORT of a noctua-localizer: evaluate its method through LocalizePair",
              &f->rpc);
#endif
  cmd->callback([common, f, run] { *run = [common, f] { return RunEval(*common, *f); }; });
}

}  // namespace noctua
