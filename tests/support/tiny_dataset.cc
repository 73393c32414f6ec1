#include "tests/support/tiny_dataset.h"

#include <unistd.h>

#include <map>
#include <memory>
#include <mutex>
#include <tuple>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "core/data/manifest.h"
#include "core/data/pose_graph.h"
#include "core/data/samples.h"
#include "core/data/synth/synthesizer.h"
#include "core/data/utias_layout.h"

namespace noctua::testing {
namespace {

TinyDataset Make(const TinyDatasetOptions& o) {
  TinyDataset d;
  d.root = fmt::format("{}/noctua_tiny_{}_{}x{}_{}r{}f_s{}_h{}_d{}", ::testing::TempDir(),
                       ::getpid(), o.width, o.height, o.runs, o.frames, o.seed,
                       static_cast<int>(o.first_repeat_hour * 10), o.num_disparities);
  d.manifest = d.root + "/manifest.txt";
  NoctuaConfig& c = d.config;
  c.synth.runs = o.runs;
  c.synth.frames = o.frames;
  c.synth.width = o.width;
  c.synth.height = o.height;
  c.synth.seed = o.seed;
  c.synth.threads = 2;
  c.synth.write_depth = false;
  // The teach run at noon, repeats from first_repeat_hour (night by default) hourly.
  c.synth.schedule.first_repeat_hour = o.first_repeat_hour;
  c.data.pairs.train_pairs = o.train_pairs;
  c.data.pairs.test_pairs = o.test_pairs;
  c.data.pairs.seed = o.seed;
  for (int r = 1; r < o.runs; ++r) c.data.pairs.query_runs.push_back(r);
  c.data.pairs.test_runs = {o.runs - 1};
  // SGBM needs num_disparities columns of margin: 48 (the public value) leaves 16 of 64.
  c.data.sgbm.num_disparities = o.num_disparities;
  c.data.loader.workers = 1;
  // The tests of the paper's losses start them at the first step; the TransNet warm-up has
  // its own test (training_test).
  c.train.transnet_warmup_steps = 0;
  c.data.loader.prefetch_batches = 2;
  c.camera.calibration = c.camera.calibration.Scaled(o.width / 512.0, o.height / 384.0);

  auto fail = [&](const Status& s) {
    ADD_FAILURE() << "tiny dataset: " << s;
    std::abort();
  };
  StatusOr<std::unique_ptr<synth::Synthesizer>> synth =
      synth::Synthesizer::Create(c.synth, CameraOptions{});
  if (!synth.ok()) fail(synth.status());
  StatusOr<synth::RenderSummary> r = synth::RenderDataset(**synth, d.root);
  if (!r.ok()) fail(r.status());
  StatusOr<UtiasDataset> dataset = ReadUtiasDataset(d.root);
  if (!dataset.ok()) fail(dataset.status());
  StatusOr<PoseGraph> graph = PoseGraph::FromDataset(*dataset);
  if (!graph.ok()) fail(graph.status());
  StatusOr<SampledPairs> pairs = SamplePairs(*dataset, *graph, c.data.pairs);
  if (!pairs.ok()) fail(pairs.status());
  Status s = WriteManifest(d.manifest, MakeManifest(*dataset, c.data.pairs, *pairs));
  if (!s.ok()) fail(s);
  return d;
}

}  // namespace

const TinyDataset& GetTinyDataset(const TinyDatasetOptions& o) {
  static std::mutex mu;
  static std::map<std::tuple<int, int, int, int, int, int, int64_t, double, int>,
                  std::unique_ptr<TinyDataset>>
      cache;
  std::lock_guard<std::mutex> lock(mu);
  auto key = std::make_tuple(o.width, o.height, o.runs, o.frames, o.train_pairs, o.test_pairs,
                             o.seed, o.first_repeat_hour, o.num_disparities);
  auto& slot = cache[key];
  if (!slot) slot = std::make_unique<TinyDataset>(Make(o));
  return *slot;
}

}  // namespace noctua::testing
