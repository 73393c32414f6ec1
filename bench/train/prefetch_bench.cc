// What the training loop's read-ahead (DataParallelModel::Prefetch, batch_prefetcher.h) saves:
// the same steps of one method on a rendered world, once with data.loader.read_ahead on and
// once off (every pair read on the training thread), seconds per step each.
//   build/bench/prefetch_bench --data WORLD [--method featnet] [--steps 12] [--batch 4]
//                              [--device cpu|cuda:N] [--config C.json] [--set key=value ...]
//                              [--first on|off]
// Prints one JSON line per mode and the saving. The first step of each mode is excluded (it
// reads with nothing to overlap). The disparity cache is off unless the config sets it, so
// each read runs SGBM, as a first epoch does.
#include <chrono>
#include <cstdio>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "core/config/config.h"
#include "core/models/method_registry.h"
#include "core/train/pair_training_model.h"
#include "core/train/training_loop.h"

namespace noctua {
namespace {

class NoSink final : public CheckpointSink {
 public:
  StatusOr<bool> Save(DataParallelModel&, const CheckpointPoint&, bool) override { return false; }
};

int Fail(const Status& s) {
  std::fprintf(stderr, "prefetch_bench: %s\n", s.ToString().c_str());
  return 1;
}

}  // namespace
}  // namespace noctua

int main(int argc, char** argv) {
  using namespace noctua;
  CLI::App app{"seconds per training step with and without the loop's read-ahead"};
  std::string data, method_name = "featnet", device = "cpu", config_path;
  std::vector<std::string> overrides;
  int64_t steps = 12, batch = 4;
  app.add_option("--data", data, "a rendered world (noctua synth)")->required();
  app.add_option("--method", method_name)->capture_default_str();
  app.add_option("--steps", steps)->capture_default_str();
  app.add_option("--batch", batch)->capture_default_str();
  app.add_option("--device", device)->capture_default_str();
  app.add_option("--config", config_path, "a noctua config (JSON)");
  app.add_option("--set", overrides, "config overrides, key=value");
  std::string first = "on";
  app.add_option("--first", first, "which mode runs first (the second finds the files cached)")
      ->check(CLI::IsMember({"on", "off"}))
      ->capture_default_str();
  CLI11_PARSE(app, argc, argv);

  StatusOr<NoctuaConfig> loaded = LoadConfig(config_path, overrides);
  if (!loaded.ok()) return Fail(loaded.status());
  NoctuaConfig config = *loaded;
  config.train.batch_size = static_cast<int>(batch);
  StatusOr<Method> method = ParseMethod(method_name);
  if (!method.ok()) return Fail(method.status());

  std::map<std::string, double> per_step;
  for (const bool on : {first == "on", first != "on"}) {
    config.data.loader.read_ahead = on ? "on" : "off";
    PairTrainingModelOptions o;
    o.data_dir = data;
    o.device = device;
    o.seed = 1;
    StatusOr<std::unique_ptr<PairTrainingModel>> model = CreatePairTrainingModel(*method, config, o);
    if (!model.ok()) return Fail(model.status());
    const TrainSchedule schedule{(*model)->num_samples(), batch, 1};
    ScheduleStepPlan plan(schedule, /*seed=*/1, /*world_size=*/1, /*rank=*/0, 0);
    Collective none;
    NoSink sink;
    TrainingLoopOptions lo;
    lo.steps_per_epoch = schedule.steps_per_epoch();
    lo.stop_after = std::min(steps, lo.steps_per_epoch);
    std::vector<double> seconds;
    lo.on_step = [&](const StepRecord& r) {
      seconds.push_back(r.step_seconds);
      return Status::Ok();
    };
    const TrainingLoopResult r = RunTrainingLoop(**model, plan, none, sink, lo);
    if (r.end != TrainingLoopResult::End::kFinished) return Fail(r.status);
    double sum = 0;
    for (size_t i = 1; i < seconds.size(); ++i) sum += seconds[i];
    const double mean = seconds.size() > 1 ? sum / static_cast<double>(seconds.size() - 1) : 0;
    per_step[on ? "read_ahead" : "on_demand"] = mean;
    nlohmann::json j = {{"mode", on ? "read_ahead" : "on_demand"},
                        {"method", method_name},
                        {"device", device},
                        {"batch", batch},
                        {"steps_timed", seconds.size() > 0 ? seconds.size() - 1 : 0},
                        {"seconds_per_step", mean}};
    std::printf("%s\n", j.dump().c_str());
  }
  std::printf("{\"saving_seconds_per_step\": %.4f, \"saving_fraction\": %.4f}\n",
              per_step["on_demand"] - per_step["read_ahead"],
              per_step["on_demand"] > 0
                  ? (per_step["on_demand"] - per_step["read_ahead"]) / per_step["on_demand"]
                  : 0.0);
  return 0;
}
