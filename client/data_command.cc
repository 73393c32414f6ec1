#include "client/data_command.h"

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <spdlog/spdlog.h>

#include <atomic>
#include <cstdio>
#include <map>
#include <memory>
#include <mutex>
#include <thread>

#include "core/data/disparity.h"
#include "core/data/image_codec.h"
#include "core/data/manifest.h"
#include "core/data/pose_graph.h"
#include "core/data/samples.h"
#include "core/data/utias_layout.h"

namespace noctua {
namespace {

struct DataFlags {
  std::string data;  // dataset root; empty: config data.root
  // manifest
  std::string out;
  int64_t seed = 0;
  int train_pairs = 0;
  int test_pairs = 0;
  int reference_run = 0;
  std::vector<int> query_runs;
  std::vector<int> test_runs;
  int max_distance = 0;
  // disparity-error
  std::vector<int> runs;
  int stride = 10;
  int max_vertices = 0;
  int threads = 0;
  std::string cache;
  // check
  bool decode = false;
  // manifest, check
  double utc_offset = 0;
  // Which optional flags were given (CLI11 options, filled at registration).
  std::map<std::string, CLI::Option*> given;
  bool Given(const std::string& name) const {
    auto it = given.find(name);
    return it != given.end() && it->second->count() > 0;
  }
};

StatusOr<NoctuaConfig> Setup(const CommonFlags& common, DataFlags* flags) {
  NOCTUA_ASSIGN_OR_RETURN(NoctuaConfig config, SetUpProcess(common, "noctua"));
  if (flags->data.empty()) flags->data = config.data.root;
  if (flags->data.empty()) {
    return InvalidArgumentError("no dataset: pass --data DIR (or set data.root in the config)");
  }
  return config;
}

UtiasReadOptions ReadOptions(const NoctuaConfig& config) {
  UtiasReadOptions o;
  o.fallback_calibration.stereo = config.camera.calibration;
  o.fallback_calibration.T_sv = config.camera.T_sv;
  return o;
}

int RunCheck(const CommonFlags& common, DataFlags flags) {
  StatusOr<NoctuaConfig> config = Setup(common, &flags);
  if (!config.ok()) return ReportFatal("noctua data check", config.status());
  UtiasReadOptions read = ReadOptions(*config);
  read.decode_images = flags.decode;
  StatusOr<UtiasDataset> ds = ReadUtiasDataset(flags.data, read);
  if (!ds.ok()) return ReportFatal("noctua data check", ds.status());
  if (flags.Given("--utc-offset")) config->data.pairs.utc_offset_hours = flags.utc_offset;
  StatusOr<PoseGraph> graph = PoseGraph::FromDataset(*ds);
  if (!graph.ok()) return ReportFatal("noctua data check", graph.status());
  const DatasetCalibration& c = ds->calibration;
  std::printf("dataset %s: %zu runs, %zu vertices, %zu edges\n", flags.data.c_str(),
              ds->runs.size(), graph->num_vertices(), graph->num_edges());
  std::printf("calibration (%s): %d x %d, fu %.6g fv %.6g cu %.6g cv %.6g baseline %.6g m\n",
              ds->calibration_from_file ? "calibration.json" : "built-in In-the-Dark fallback",
              c.width, c.height, c.stereo.fu, c.stereo.fv, c.stereo.cu, c.stereo.cv,
              c.stereo.baseline);
  std::printf("%6s %9s %11s %6s %6s\n", "run", "vertices", "local hour", "depth", "gps");
  for (const RunData& r : ds->runs) {
    StatusOr<double> hour = RunLocalHour(r, config->data.pairs.utc_offset_hours);
    std::printf("%6d %9zu %11s %6s %6zu\n", r.run, r.poses.size(),
                hour.ok() ? fmt::format("{:.2f}", *hour).c_str() : "-", r.has_depth ? "yes" : "no",
                r.gps.size());
  }
  return 0;
}

int RunManifest(const CommonFlags& common, DataFlags flags) {
  StatusOr<NoctuaConfig> config = Setup(common, &flags);
  if (!config.ok()) return ReportFatal("noctua data manifest", config.status());
  PairOptions o = config->data.pairs;
  if (flags.Given("--seed")) o.seed = flags.seed;
  if (flags.Given("--train-pairs")) o.train_pairs = flags.train_pairs;
  if (flags.Given("--test-pairs")) o.test_pairs = flags.test_pairs;
  if (flags.Given("--reference-run")) o.reference_run = flags.reference_run;
  if (flags.Given("--query-runs")) o.query_runs = flags.query_runs;
  if (flags.Given("--test-runs")) o.test_runs = flags.test_runs;
  if (flags.Given("--max-distance")) o.max_topological_distance = flags.max_distance;
  if (flags.Given("--utc-offset")) o.utc_offset_hours = flags.utc_offset;
  Status valid = o.Validate();
  if (!valid.ok()) return ReportFatal("noctua data manifest", valid);
  UtiasReadOptions read = ReadOptions(*config);
  StatusOr<UtiasDataset> ds = ReadUtiasDataset(flags.data, read);
  if (!ds.ok()) return ReportFatal("noctua data manifest", ds.status());
  StatusOr<PoseGraph> graph = PoseGraph::FromDataset(*ds);
  if (!graph.ok()) return ReportFatal("noctua data manifest", graph.status());
  StatusOr<SampledPairs> pairs = SamplePairs(*ds, *graph, o);
  if (!pairs.ok()) return ReportFatal("noctua data manifest", pairs.status());
  const Manifest m = MakeManifest(*ds, o, *pairs);
  Status w = WriteManifest(flags.out, m);
  if (!w.ok()) return ReportFatal("noctua data manifest", w);
  std::printf(
      "manifest %s: reference run %d; train runs %s: %zu pairs; test runs %s: %zu "
      "pairs; seed %lld; dataset %s\n",
      flags.out.c_str(), m.plan.reference_run,
      fmt::format("{}", fmt::join(m.plan.train_runs, ",")).c_str(), m.train.size(),
      fmt::format("{}", fmt::join(m.plan.test_runs, ",")).c_str(), m.test.size(),
      static_cast<long long>(m.seed), m.dataset_sha256.substr(0, 16).c_str());
  return 0;
}

void PrintStatsRow(const std::string& name, const std::string& hour, int vertices,
                   const DisparityErrorStats& s) {
  std::printf("%-8s %6s %8d %8.1f%% %9.3f %9.3f %9.3f %9.3f %8.1f%% %8.1f%%\n", name.c_str(),
              hour.c_str(), vertices, 100 * s.density(), s.bias(), s.mean_abs(), s.median_abs(),
              s.rms(), 100 * s.fraction_over_1px(), 100 * s.fraction_over_3px());
}

int RunDisparityError(const CommonFlags& common, DataFlags flags) {
  const char* kName = "noctua data disparity-error";
  StatusOr<NoctuaConfig> config = Setup(common, &flags);
  if (!config.ok()) return ReportFatal(kName, config.status());
  if (flags.stride < 1) return ReportFatal(kName, InvalidArgumentError("--stride must be >= 1"));
  UtiasReadOptions read = ReadOptions(*config);
  read.runs = flags.runs;
  StatusOr<UtiasDataset> ds = ReadUtiasDataset(flags.data, read);
  if (!ds.ok()) return ReportFatal(kName, ds.status());
  StatusOr<DisparityCache> cache = DisparityCache::Open(
      flags.Given("--cache") ? flags.cache : config->data.loader.disparity_cache,
      config->data.sgbm);
  if (!cache.ok()) return ReportFatal(kName, cache.status());

  std::vector<VertexId> work;
  for (const RunData& r : ds->runs) {
    if (!flags.runs.empty() &&
        std::find(flags.runs.begin(), flags.runs.end(), r.run) == flags.runs.end()) {
      continue;
    }
    if (!r.has_depth) {
      spdlog::warn("run {} has no depth/left folder: skipped", r.run);
      continue;
    }
    int taken = 0;
    for (size_t i = 0; i < r.poses.size(); i += flags.stride) {
      if (flags.max_vertices > 0 && taken >= flags.max_vertices) break;
      work.push_back(VertexId{r.run, r.poses[i]});
      ++taken;
    }
  }
  if (work.empty()) {
    return ReportFatal(kName, FailedPreconditionError(fmt::format(
                                  "{}: no vertex with ground-truth depth (rendered data writes "
                                  "run_*/depth/left/*.pfm)",
                                  flags.data)));
  }
  const int threads = flags.threads > 0
                          ? flags.threads
                          : std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
  const DatasetCalibration& c = ds->calibration;
  std::map<int, DisparityErrorStats> per_run;
  std::map<int, int> vertices;
  std::mutex mu;
  Status first_error;
  std::atomic<size_t> next{0};
  std::atomic<int> hits{0};
  auto worker = [&] {
    for (size_t i; (i = next.fetch_add(1)) < work.size();) {
      const VertexId v = work[i];
      auto result = [&]() -> StatusOr<DisparityErrorStats> {
        NOCTUA_ASSIGN_OR_RETURN(Image left,
                                ReadImageFile(ds->layout.ImagePath(v, StereoSide::kLeft)));
        NOCTUA_ASSIGN_OR_RETURN(Image right,
                                ReadImageFile(ds->layout.ImagePath(v, StereoSide::kRight)));
        bool hit = false;
        NOCTUA_ASSIGN_OR_RETURN(FloatImage disparity, cache->Get(left, right, &hit));
        hits += hit;
        NOCTUA_ASSIGN_OR_RETURN(
            FloatImage depth,
            ReadDepthFile(ds->layout.DepthPath(v, StereoSide::kLeft), c.width, c.height));
        return CompareDisparity(disparity, depth, c.stereo.fu, c.stereo.baseline, config->data.sgbm,
                                config->camera.min_depth, config->camera.max_depth);
      }();
      std::lock_guard<std::mutex> lock(mu);
      if (!result.ok()) {
        if (first_error.ok()) first_error = result.status().WithContext(ToString(v));
        return;
      }
      per_run[v.run].Add(*result);
      ++vertices[v.run];
    }
  };
  std::vector<std::thread> pool;
  for (int t = 0; t < threads; ++t) pool.emplace_back(worker);
  for (std::thread& t : pool) t.join();
  if (!first_error.ok()) return ReportFatal(kName, first_error);

  std::printf("SGBM disparity vs rendered depth (%s; %zu vertices, stride %d, %d from cache)\n",
              flags.data.c_str(), work.size(), flags.stride, hits.load());
  std::printf("%-8s %6s %8s %9s %9s %9s %9s %9s %9s %9s\n", "run", "hour", "vertices", "density",
              "bias (px)", "|e| mean", "|e| med", "rms (px)", ">1 px", ">3 px");
  DisparityErrorStats all;
  for (const auto& [run, s] : per_run) {
    StatusOr<double> hour = RunLocalHour(*ds->FindRun(run), config->data.pairs.utc_offset_hours);
    PrintStatsRow(fmt::format("{}", run), hour.ok() ? fmt::format("{:.1f}", *hour) : "-",
                  vertices[run], s);
    all.Add(s);
  }
  PrintStatsRow("all", "", static_cast<int>(work.size()), all);
  std::printf(
      "density: pixels with an SGBM estimate among those whose true disparity is in "
      "[%d, %d] px; errors (estimate - truth) over those pixels.\n",
      config->data.sgbm.min_disparity,
      config->data.sgbm.min_disparity + config->data.sgbm.num_disparities - 1);
  return 0;
}

}  // namespace

void AddDataCommand(CLI::App* app, const CommonFlags* common, std::function<int()>* run) {
  CLI::App* data = app->add_subcommand("data", "Dataset tools: check, manifest, disparity-error");
  data->require_subcommand(1);
  data->fallthrough();

  {
    auto flags = std::make_shared<DataFlags>();
    CLI::App* cmd = data->add_subcommand("check", "Validate a dataset in the UTIAS layout");
    cmd->add_option("--data", flags->data, "Dataset root (default: config data.root)");
    cmd->add_flag("--decode", flags->decode, "Also decode every image and check its size (slow)");
    flags->given["--utc-offset"] = cmd->add_option(
        "--utc-offset", flags->utc_offset, "Local time = UTC + this, hours (data.pairs, -4)");
    cmd->callback(
        [common, flags, run] { *run = [common, flags] { return RunCheck(*common, *flags); }; });
  }
  {
    auto flags = std::make_shared<DataFlags>();
    CLI::App* cmd = data->add_subcommand(
        "manifest", "Draw train/test pairs by the paper's protocol and write a manifest");
    cmd->add_option("--data", flags->data, "Dataset root (default: config data.root)");
    cmd->add_option("--out", flags->out, "Manifest file to write")->required();
    auto& g = flags->given;
    g["--seed"] = cmd->add_option("--seed", flags->seed, "Sampling seed (data.pairs.seed)");
    g["--train-pairs"] = cmd->add_option("--train-pairs", flags->train_pairs,
                                         "Training pairs (data.pairs.train_pairs, 20000)");
    g["--test-pairs"] = cmd->add_option("--test-pairs", flags->test_pairs,
                                        "Test pairs (data.pairs.test_pairs, 4000)");
    g["--reference-run"] = cmd->add_option("--reference-run", flags->reference_run,
                                           "Daytime reference run (data.pairs.reference_run, 0)");
    g["--query-runs"] = cmd->add_option("--query-runs", flags->query_runs,
                                        "Night query runs (default: by timestamps)")
                            ->delimiter(',');
    g["--test-runs"] = cmd->add_option("--test-runs", flags->test_runs,
                                       "Query runs held out for testing (default: every third)")
                           ->delimiter(',');
    g["--max-distance"] = cmd->add_option("--max-distance", flags->max_distance,
                                          "Most pose-graph edges between map and live vertex (4)");
    g["--utc-offset"] =
        cmd->add_option("--utc-offset", flags->utc_offset,
                        "Local time = UTC + this, hours, for finding night runs (data.pairs, -4)");
    cmd->callback(
        [common, flags, run] { *run = [common, flags] { return RunManifest(*common, *flags); }; });
  }
  {
    auto flags = std::make_shared<DataFlags>();
    CLI::App* cmd = data->add_subcommand(
        "disparity-error", "Report StereoSGBM disparity error against rendered true depth");
    cmd->add_option("--data", flags->data, "Dataset root (default: config data.root)");
    cmd->add_option("--runs", flags->runs, "Runs to measure (default: all with depth)")
        ->delimiter(',');
    cmd->add_option("--stride", flags->stride, "Measure every stride-th vertex of a run")
        ->capture_default_str();
    cmd->add_option("--max-vertices", flags->max_vertices, "At most this many per run (0: all)")
        ->capture_default_str();
    cmd->add_option("--threads", flags->threads, "Worker threads (0: one per core)")
        ->capture_default_str();
    flags->given["--cache"] =
        cmd->add_option("--cache", flags->cache,
                        "Disparity cache directory (default: data.loader.disparity_cache)");
    cmd->callback([common, flags, run] {
      *run = [common, flags] { return RunDisparityError(*common, *flags); };
    });
  }
}

}  // namespace noctua
