// noctua-coordinator: holds training jobs, shards pairs across workers, runs rendezvous and
// fault handling (docs/distributed.md). Serves noctua.v1.Jobs and noctua.v1.Workers next to
// gRPC health and reflection; job state persists in --state-dir and survives restarts.
#include <utility>

#include <CLI/CLI.hpp>
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "core/config/command_line.h"
#include "core/util/files.h"
#include "server/coordinator/coordinator.h"
#include "rpc/tls.h"
#include "rpc/token.h"
#include "server/grpc_server.h"

int main(int argc, char** argv) {
  using namespace noctua;
  ServerShell::BlockShutdownSignals();
  CLI::App app{"noctua-coordinator: the training-job coordinator (gRPC)"};
  CommonFlags common;
  ServerFlags server_flags;
  server_flags.listen = "0.0.0.0:50051";
  std::string state_dir = "noctua-state";
  std::string token_file, worker_token_file;
  bool no_auth = false;
  std::string verify = "crc32";
  bool salvage_journal = false;
  TlsFlags tls;
  AddCommonFlags(&app, &common);
  AddServerFlags(&app, &server_flags);
  app.add_option("--state-dir", state_dir, "Directory for the coordinator's persistent job state")
      ->capture_default_str();
  app.add_option("--token-file", token_file,
                 "File holding the jobs token: submitting, watching and cancelling jobs "
                 "(default: <state-dir>/token, created with a random token if missing)");
  app.add_option("--worker-token-file", worker_token_file,
                 "File holding the worker token: the training workers' RPCs (default: "
                 "<state-dir>/worker-token, created with a random token if missing); naming "
                 "the --token-file lets one token open both");
  app.add_flag("--no-auth", no_auth,
               "Accept RPCs without a token (only for closed networks and tests)");
  app.add_option("--verify-checkpoints", verify,
                 "What to check of a committed checkpoint file: none, size or crc32 (reads the "
                 "whole file once per commit)")
      ->capture_default_str()
      ->check(CLI::IsMember({"none", "size", "crc32"}));
  app.add_flag("--salvage-journal", salvage_journal,
               "If the journal is damaged (not merely torn by a crash), start from its whole "
               "records before the damage and move the damaged file aside; the jobs' changes "
               "after it are lost");
  std::string data_root, checkpoint_root;
  app.add_option("--data-root", data_root,
                 "Submitted jobs' data_path must lie inside this directory (default: anywhere)");
  app.add_option("--checkpoint-root", checkpoint_root,
                 "Submitted jobs' checkpoint_dir must lie inside this directory (default: "
                 "anywhere)");
  AddServerTlsFlags(&app, &tls);
  NOCTUA_CLI_PARSE(app, argc, argv);

  StatusOr<NoctuaConfig> config = SetUpProcess(common, "coordinator");
  if (!config.ok()) return ReportFatal("noctua-coordinator", config.status());
  if (Status s = MakeDirectories(state_dir); !s.ok()) {
    return ReportFatal("noctua-coordinator", s.WithContext("--state-dir"));
  }
  CoordinatorOptions options;
  options.store.state_dir = state_dir;
  options.store.salvage_journal = salvage_journal;
  for (const auto& [flag, root] : {std::pair{"--data-root", &data_root},
                                   std::pair{"--checkpoint-root", &checkpoint_root}}) {
    if (!root->empty() && (*root)[0] != '/') {
      return ReportFatal("noctua-coordinator",
                         InvalidArgumentError(fmt::format("{}: must be an absolute path", flag)));
    }
  }
  options.store.roots = {data_root, checkpoint_root};
  if (data_root.empty()) {
    spdlog::warn("jobs may name any data_path (--data-root confines them)");
  }
  if (checkpoint_root.empty()) {
    spdlog::warn("jobs may name any checkpoint_dir (--checkpoint-root confines them)");
  }
  options.store.verify = verify == "none"    ? CheckpointVerification::kNone
                         : verify == "crc32" ? CheckpointVerification::kCrc32
                                             : CheckpointVerification::kSize;
  if (!no_auth) {
    // An explicit file must exist and hold a token; the defaults in the state directory are
    // made on first start.
    auto load = [&](const std::string& flag, const std::string& file, const char* fallback)
        -> StatusOr<std::pair<std::string, std::string>> {
      const std::string path = file.empty() ? state_dir + "/" + fallback : file;
      StatusOr<std::string> t = file.empty() ? LoadOrCreateTokenFile(path) : LoadToken(path);
      if (!t.ok()) return t.status().WithContext(flag);
      return std::pair{*t, path};
    };
    StatusOr<std::pair<std::string, std::string>> jobs = load("--token-file", token_file, "token");
    if (!jobs.ok()) return ReportFatal("noctua-coordinator", jobs.status());
    StatusOr<std::pair<std::string, std::string>> workers =
        load("--worker-token-file", worker_token_file, "worker-token");
    if (!workers.ok()) return ReportFatal("noctua-coordinator", workers.status());
    options.token = jobs->first;
    options.worker_token = workers->first;
    spdlog::info("jobs RPCs need the token in {}; workers' RPCs the token in {}", jobs->second,
                 workers->second);
    if (options.token == options.worker_token) {
      spdlog::warn("the jobs and worker tokens are the same: a worker's credential can submit "
                   "and cancel jobs");
    }
  } else {
    spdlog::warn("--no-auth: RPCs are not authenticated");
  }
  StatusOr<std::shared_ptr<grpc::ServerCredentials>> creds = MakeServerCredentials(tls);
  if (!creds.ok()) return ReportFatal("noctua-coordinator", creds.status());

  StatusOr<std::unique_ptr<Coordinator>> coordinator = Coordinator::Create(options);
  if (!coordinator.ok()) {
    return ReportFatal("noctua-coordinator", coordinator.status().WithContext("--state-dir " + state_dir));
  }
  ServerShell shell(server_flags);
  if (Status s = shell.Start((*coordinator)->services(), *creds); !s.ok()) {
    return ReportFatal("noctua-coordinator", s);
  }
  (*coordinator)->Start();
  shell.SetServing(true, {"noctua.v1.Jobs", "noctua.v1.Workers"});
  spdlog::info("state in {}{}", state_dir, tls.cert.empty() ? "" : " (TLS)");
  shell.WaitForShutdownSignal([&] { (*coordinator)->Stop(); });
  return 0;
}
