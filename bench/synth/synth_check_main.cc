// synth_check: the classical day-to-night check of a rendered world (same code as
// `noctua synth-check`), plus an optional contact sheet, in a small binary.
//   synth_check [--config FILE] [--set synth.x=y] --runs 31 --frames 300 --pairs-per-run 6
//               [--preview sheet.png] [--markdown table.md]
#include <CLI/CLI.hpp>
#include <cstdio>

#include "core/config/command_line.h"
#include "core/data/synth/classical_check.h"
#include "core/data/synth/preview.h"
#include "core/util/files.h"

int main(int argc, char** argv) {
  using namespace noctua;
  CLI::App app{"synth_check: SIFT + SGBM + RANSAC on a rendered day/night world"};
  CommonFlags common;
  AddCommonFlags(&app, &common);
  int runs = 31, frames = 300, pairs = 6, width = 512, height = 384, threads = 0, places = 3;
  int64_t seed = 1;
  std::string preview, markdown;
  app.add_option("--runs", runs)->capture_default_str();
  app.add_option("--frames", frames)->capture_default_str();
  app.add_option("--pairs-per-run", pairs)->capture_default_str();
  app.add_option("--width", width)->capture_default_str();
  app.add_option("--height", height)->capture_default_str();
  app.add_option("--threads", threads)->capture_default_str();
  app.add_option("--seed", seed)->capture_default_str();
  app.add_option("--preview", preview);
  app.add_option("--preview-places", places)->capture_default_str();
  app.add_option("--markdown", markdown);
  NOCTUA_CLI_PARSE(app, argc, argv);
  StatusOr<NoctuaConfig> config = SetUpProcess(common, "synth_check");
  if (!config.ok()) return ReportFatal("synth_check", config.status());
  SynthOptions o = config->synth;
  o.runs = runs;
  o.frames = frames;
  o.width = width;
  o.height = height;
  o.threads = threads;
  o.seed = seed;
  StatusOr<std::unique_ptr<synth::Synthesizer>> s = synth::Synthesizer::Create(o, config->camera);
  if (!s.ok()) return ReportFatal("synth_check", s.status());
  if (!preview.empty()) {
    const Status st =
        synth::WriteContactSheet(**s, preview, places, synth::ResolveThreads(threads));
    if (!st.ok()) return ReportFatal("synth_check", st);
  }
  if (pairs <= 0) return 0;
  synth::ClassicalCheckOptions co;
  co.pairs_per_run = pairs;
  co.ransac = config->ransac;
  co.sgbm = config->data.sgbm;
  co.threads = threads;
  StatusOr<synth::ClassicalCheckReport> report = synth::RunClassicalCheck(**s, co);
  if (!report.ok()) return ReportFatal("synth_check", report.status());
  std::fputs(report->Table().c_str(), stdout);
  if (!markdown.empty()) {
    const Status st = WriteFileAtomic(markdown, report->Table());
    if (!st.ok()) return ReportFatal("synth_check", st);
  }
  return 0;
}
