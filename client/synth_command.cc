#include "client/synth_command.h"

#include <spdlog/spdlog.h>

#include <cstdio>
#include <memory>
#include <optional>
#include <string>

#include "core/data/synth/classical_check.h"
#include "core/data/synth/preview.h"
#include "core/data/synth/synthesizer.h"
#include "core/util/files.h"

namespace noctua {
namespace {

// Flags that override the config's synth section when given.
struct SynthFlags {
  std::string out;
  std::optional<int64_t> seed;
  std::optional<int> runs, frames, width, height, threads;
  std::string preview;
  int preview_places = 4;
  // synth-check
  int pairs_per_run = 12;
  std::string markdown;
};

void AddShared(CLI::App* cmd, SynthFlags* f) {
  cmd->add_option("--seed", f->seed, "Random seed (config: synth.seed)");
  cmd->add_option("--runs", f->runs, "Runs: run 0 teaches by day, the rest repeat (synth.runs)");
  cmd->add_option("--frames", f->frames, "Keyframes per run (synth.frames)");
  cmd->add_option("--width", f->width, "Image width in pixels (synth.width)");
  cmd->add_option("--height", f->height, "Image height in pixels (synth.height)");
  cmd->add_option("--threads", f->threads, "Render threads, 0: all cores (synth.threads)");
}

StatusOr<NoctuaConfig> LoadWithFlags(const CommonFlags& common, const SynthFlags& f,
                                     const char* name) {
  NOCTUA_ASSIGN_OR_RETURN(NoctuaConfig config, SetUpProcess(common, name));
  SynthOptions& s = config.synth;
  if (f.seed) s.seed = *f.seed;
  if (f.runs) s.runs = *f.runs;
  if (f.frames) s.frames = *f.frames;
  if (f.width) s.width = *f.width;
  if (f.height) s.height = *f.height;
  if (f.threads) s.threads = *f.threads;
  NOCTUA_RETURN_IF_ERROR(s.Validate().WithContext("flags"));
  return config;
}

int RunSynth(const CommonFlags& common, const SynthFlags& f) {
  StatusOr<NoctuaConfig> config = LoadWithFlags(common, f, "noctua");
  if (!config.ok()) return ReportFatal("noctua synth", config.status());
  if (f.out.empty() && f.preview.empty()) {
    return ReportFatal("noctua synth",
                       InvalidArgumentError("give --out DIR and/or --preview FILE"));
  }
  StatusOr<std::unique_ptr<synth::Synthesizer>> s =
      synth::Synthesizer::Create(config->synth, config->camera);
  if (!s.ok()) return ReportFatal("noctua synth", s.status());
  if (!f.preview.empty()) {
    const Status st = synth::WriteContactSheet(**s, f.preview, f.preview_places,
                                               synth::ResolveThreads(config->synth.threads));
    if (!st.ok()) return ReportFatal("noctua synth", st);
    spdlog::info("synth: contact sheet (columns: day, dusk, night) written to {}", f.preview);
  }
  if (!f.out.empty()) {
    StatusOr<synth::RenderSummary> summary = synth::RenderDataset(**s, f.out);
    if (!summary.ok()) return ReportFatal("noctua synth", summary.status());
    std::printf(
        "rendered %d runs, %d stereo frames in %.1f s on %d threads (%.2f frames/s, "
        "%.3f frames/s/thread)\n",
        summary->runs, summary->frames, summary->seconds, summary->threads,
        summary->frames_per_second(), summary->frames_per_second() / summary->threads);
  }
  return 0;
}

int RunCheck(const CommonFlags& common, const SynthFlags& f) {
  StatusOr<NoctuaConfig> config = LoadWithFlags(common, f, "noctua");
  if (!config.ok()) return ReportFatal("noctua synth-check", config.status());
  StatusOr<std::unique_ptr<synth::Synthesizer>> s =
      synth::Synthesizer::Create(config->synth, config->camera);
  if (!s.ok()) return ReportFatal("noctua synth-check", s.status());
  synth::ClassicalCheckOptions o;
  o.pairs_per_run = f.pairs_per_run;
  o.ransac = config->ransac;
  o.sgbm = config->data.sgbm;
  o.threads = config->synth.threads;
  StatusOr<synth::ClassicalCheckReport> report = synth::RunClassicalCheck(**s, o);
  if (!report.ok()) return ReportFatal("noctua synth-check", report.status());
  const std::string table = report->Table();
  std::fputs(table.c_str(), stdout);
  if (!f.markdown.empty()) {
    const Status st = WriteFileAtomic(f.markdown, table);
    if (!st.ok()) return ReportFatal("noctua synth-check", st);
  }
  return 0;
}

}  // namespace

void AddSynthCommands(CLI::App* app, const CommonFlags* common, std::function<int()>* run) {
  auto f = std::make_shared<SynthFlags>();
  CLI::App* cmd =
      app->add_subcommand("synth",
                          "Render a day/night world in the UTIAS layout (runs, stereo PNGs, depth, "
                          "transforms; docs/synth.md)");
  cmd->add_option("--out", f->out, "Dataset root to write");
  AddShared(cmd, f.get());
  cmd->add_option("--preview", f->preview,
                  "Also write a PNG contact sheet: the same places by day, dusk and night");
  cmd->add_option("--preview-places", f->preview_places, "Rows (places) of the contact sheet")
      ->capture_default_str();
  cmd->callback([common, f, run] { *run = [common, f] { return RunSynth(*common, *f); }; });

  auto g = std::make_shared<SynthFlags>();
  CLI::App* check =
      app->add_subcommand("synth-check",
                          "Measure a rendered world with SIFT + SGBM + RANSAC: success by light "
                          "condition (day-to-day vs day-to-night)");
  AddShared(check, g.get());
  check->add_option("--pairs-per-run", g->pairs_per_run, "Repeat keyframes tested per run")
      ->capture_default_str();
  check->add_option("--markdown", g->markdown, "Also write the table to this file");
  check->callback([common, g, run] { *run = [common, g] { return RunCheck(*common, *g); }; });
}

}  // namespace noctua
