// learning_curve: does training teach the networks to localize? Trains one single-stage
// learned method (featnet, joint, ...) on a fixed set of training pairs and, every
// --eval-every steps, localizes the training pairs and a held-out set with the same
// inference path as `noctua eval` (InferPairs: the networks in eval mode, the soft matcher,
// stereo back-projection, RANSAC), printing success and pose errors, and the quality of the
// raw matches against the ground truth (how far each soft match lands from where the true
// pose projects its source keypoint). One JSON object per evaluation and per logged step
// goes to --json (JSON lines), for docs/results.md's learning curves.
//
//   learning_curve --data DIR --manifest FILE --method featnet [--train-pairs 8]
//                  [--train-eval-pairs 0]
//                  [--val-pairs 0] [--steps 100] [--eval-every 20] [--json curve.jsonl]
//                  [--device cpu|cuda:N] [--eval-match-weights zncc uniform] [--diagnose]
//                  [--config cfg.json] [--set train.learning_rate=1e-4 ...]
//
// The training pairs are the first --train-pairs of the manifest's train split; the
// held-out pairs the first --val-pairs of its test split. Batches of train.batch_size are
// drawn from the training pairs in a seeded shuffled order (train.seed).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <numeric>
#include <string>
#include <vector>

#include <ATen/ATen.h>
#include <CLI/CLI.hpp>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "core/config/command_line.h"
#include "core/data/loader.h"
#include "core/data/manifest.h"
#include "core/data/utias_layout.h"
#include "core/geometry/path_errors.h"
#include "core/inference/checkpoint.h"
#include "core/inference/model_bundle.h"
#include "core/inference/pair_inference.h"
#include "core/models/device_name.h"
#include "core/models/feature_ops.h"
#include "core/models/method_registry.h"
#include "core/models/soft_matcher.h"
#include "core/models/stereo_points.h"
#include "core/train/training_step.h"

namespace noctua {
namespace {

using Clock = std::chrono::steady_clock;

double Median(std::vector<double> v) {
  if (v.empty()) return NAN;
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

// Where the soft matches land against the ground truth (TrueMatchErrors).
struct MatchQuality {
  std::vector<double> errors_px;
  void Add(const PoseEstimate& r, const at::Tensor& source_disparity, const SE3& T_ts,
           const StereoCamera& camera) {
    const std::vector<double> e = TrueMatchErrors(r, source_disparity, T_ts, camera);
    errors_px.insert(errors_px.end(), e.begin(), e.end());
  }
  double FractionBelow(double px) const {
    if (errors_px.empty()) return 0;
    return static_cast<double>(std::count_if(errors_px.begin(), errors_px.end(),
                                             [px](double e) { return e < px; })) /
           static_cast<double>(errors_px.size());
  }
};

struct SetEvaluation {
  int pairs = 0, localized = 0, successes = 0;
  std::vector<double> translation, yaw;  // planar translation error (m), |yaw| (deg)
  double inliers = 0;
  MatchQuality matches;
  nlohmann::json Json() const {
    return {{"pairs", pairs},
            {"localized", localized},
            {"success_rate", pairs ? static_cast<double>(successes) / pairs : 0.0},
            {"median_translation_m", Median(translation)},
            {"median_yaw_deg", Median(yaw)},
            {"mean_inliers", pairs ? inliers / pairs : 0.0},
            {"median_match_error_px", Median(matches.errors_px)},
            {"matches_within_2px", matches.FractionBelow(2.0)},
            {"matches_within_5px", matches.FractionBelow(5.0)}};
  }
};

StatusOr<SetEvaluation> EvaluateSet(ModelBundle& bundle, PairLoader& loader, size_t n,
                                    const NoctuaConfig& config, const CameraMounting& mount) {
  SetEvaluation out;
  const SuccessCriterion criterion;
  const size_t chunk = 4;
  for (size_t first = 0; first < n; first += chunk) {
    std::vector<size_t> idx(std::min(chunk, n - first));
    std::iota(idx.begin(), idx.end(), first);
    NOCTUA_ASSIGN_OR_RETURN(PairBatch b, loader.Read(idx));
    PairInferenceInputs in;
    in.source_left = b.source_left;
    in.target_left = b.target_left;
    in.source_disparity = b.source_disparity;
    in.target_disparity = b.target_disparity;
    NOCTUA_ASSIGN_OR_RETURN(in.calibration, BatchCalibration(b.calibration));
    NOCTUA_ASSIGN_OR_RETURN(std::vector<PoseEstimate> r,
                            InferPairs(bundle, in, config, config.ransac));
    NOCTUA_ASSIGN_OR_RETURN(StereoCamera camera,
                            StereoCamera::Create(in.calibration, config.camera.min_depth,
                                                 config.camera.max_depth));
    for (size_t i = 0; i < r.size(); ++i) {
      ++out.pairs;
      out.matches.Add(r[i], b.source_disparity[static_cast<int64_t>(i)],
                      b.samples[i].T_ts.se3(), camera);
      out.inliers += r[i].inliers;
      if (!r[i].localized()) continue;
      ++out.localized;
      const PathError e = ComputePathError(mount.ToVehicle(r[i].T_target_source),
                                           mount.ToVehicle(b.samples[i].T_ts));
      out.translation.push_back(std::hypot(e.dx, e.dy));
      out.yaw.push_back(std::abs(e.dtheta_deg));
      out.successes += criterion.IsSuccess(e) ? 1 : 0;
    }
  }
  return out;
}

// What the matcher sees on one pair, for debugging: the scale of each descriptor block, the
// ZNCC at the true match against the best elsewhere, the soft and the hard arg-max's errors,
// and how peaked the softmax is.
nlohmann::json Diagnose(ModelBundle& bundle, const PairBatch& b, const NoctuaConfig& config) {
  torch::NoGradGuard no_grad;
  bundle.SetTraining(false);
  const StereoCalibration c = *BatchCalibration(b.calibration);
  const StereoCamera camera =
      *StereoCamera::Create(c, config.camera.min_depth, config.camera.max_depth);
  // The loader's batch is on the CPU; every tensor below lives where the networks do.
  const at::Device dev = bundle.device;
  PairForward f = *ForwardPair(bundle, b.source_left.narrow(0, 0, 1).to(dev),
                               b.target_left.narrow(0, 0, 1).to(dev), true);
  nlohmann::json j;
  // RMS of each block of the dense descriptor (relu1_2, relu2_2, relu3_3, relu4_3).
  const int64_t blocks[] = {64, 128, 256, 512};
  int64_t at_channel = 0;
  for (int64_t n : blocks) {
    j["block_rms"].push_back(
        f.source.descriptors.narrow(1, at_channel, n).pow(2).mean().sqrt().item<double>());
    at_channel += n;
  }
  at::Tensor zncc = *DenseZncc(f.source.keypoint_descriptors, f.target.descriptors);  // 1 N M
  const int64_t W = f.target.descriptors.size(3), H = f.target.descriptors.size(2);
  at::Tensor p = at::softmax(zncc * config.train.match_temperature, 2);
  StereoPoints sp = *BackProjectKeypoints(f.source.keypoints,
                                          b.source_disparity.narrow(0, 0, 1).to(dev), camera);
  at::Tensor gt = ProjectPoints(
      TransformPoints(b.T_ts.narrow(0, 0, 1).to(dev, at::kFloat), sp.points), c);  // 1 N 2
  at::Tensor coords = PixelCoordinates(H, W, zncc.options());
  at::Tensor soft = at::matmul(p, coords);
  at::Tensor hard = coords.index_select(0, std::get<1>(zncc.max(2)).squeeze(0)).unsqueeze(0);
  at::Tensor inside = sp.valid & (gt.select(-1, 0) >= 0) & (gt.select(-1, 0) <= W - 1) &
                      (gt.select(-1, 1) >= 0) & (gt.select(-1, 1) <= H - 1);
  at::Tensor gi = at::round(gt).clamp_min(0);
  at::Tensor gidx = (gi.select(-1, 1).clamp_max(H - 1) * W + gi.select(-1, 0).clamp_max(W - 1))
                        .to(at::kLong);
  at::Tensor z_gt = zncc.gather(2, gidx.unsqueeze(2)).squeeze(2);
  at::Tensor z_max = std::get<0>(zncc.max(2));
  at::Tensor m = inside.squeeze(0);
  auto med = [&](const at::Tensor& t) { return t.squeeze(0).index({m}).median().item<double>(); };
  j["keypoints_inside"] = m.sum().item<int64_t>();
  j["median_soft_error_px"] = med((soft - gt).norm(2, -1));
  j["median_hard_error_px"] = med((hard - gt).norm(2, -1));
  j["hard_within_2px"] =
      ((hard - gt).norm(2, -1).squeeze(0).index({m}) < 2).to(at::kFloat).mean().item<double>();
  j["median_zncc_at_truth"] = med(z_gt);
  j["median_zncc_max"] = med(z_max);
  j["median_peak_probability"] = med(std::get<0>(p.max(2)));
  j["median_keypoint_score"] = f.source.keypoint_scores.median().item<double>();
  return j;
}

// The gradient each loss term alone (times its weight) sends into each part of the networks,
// on one batch: how the terms share what they have in common. Every other weight is 0 and the
// TransNet warm-up is off, so each term's backward is exactly its share of a real step's
// (before clipping). Leaves the gradients zeroed.
StatusOr<nlohmann::json> GradientBalance(ModelBundle& bundle, const PairBatch& b,
                                         const NoctuaConfig& config) {
  struct Term {
    const char* name;
    double LossWeights::*weight;
  };
  const Term terms[] = {{"keypoint", &LossWeights::keypoint}, {"pose", &LossWeights::pose},
                        {"match", &LossWeights::match},       {"style", &LossWeights::style},
                        {"content", &LossWeights::content}};
  nlohmann::json out;
  for (const Term& term : terms) {
    if (config.train.weights.*term.weight == 0) continue;
    NoctuaConfig c = config;
    c.train.transnet_warmup_steps = 0;
    for (const Term& other : terms) c.train.weights.*other.weight = 0;
    c.train.weights.*term.weight = config.train.weights.*term.weight;
    NOCTUA_ASSIGN_OR_RETURN(std::unique_ptr<StageTrainer> t, StageTrainer::Create(&bundle, 0, c));
    t->ZeroGrad();
    NOCTUA_ASSIGN_OR_RETURN(StepLosses l, t->ForwardBackward(b, /*pose_enabled=*/true));
    if (!l.terms.count(term.name)) {  // not a loss of this method (style without TransNet)
      t->ZeroGrad();
      continue;
    }
    nlohmann::json j = {{"loss", l.terms.at(term.name)},
                        {"weight", config.train.weights.*term.weight}};
    auto add = [&](const torch::nn::Module* m, const std::string& group,
                   const std::string& prefix) {
      if (m == nullptr) return;
      double sum = 0;
      for (const auto& p : m->named_parameters()) {
        if (p.key().rfind(prefix, 0) != 0 || !p.value().grad().defined()) continue;
        sum += p.value().grad().pow(2).sum().item<double>();
      }
      j["grad_norm"][group] = std::sqrt(sum);
    };
    const torch::nn::Module* featnet = bundle.featnet.is_empty() ? nullptr : bundle.featnet.get();
    add(featnet, "featnet.encoder", "encoder.");
    add(featnet, "featnet.detector", "detector.");
    add(featnet, "featnet.score", "score.");
    add(bundle.transnet.is_empty() ? nullptr : bundle.transnet.get(), "transnet", "");
    out[term.name] = j;
    t->ZeroGrad();
  }
  return out;
}

struct Flags {
  std::string data, manifest, method = "featnet", json, init, save, device = "cpu";
  int train_pairs = 8, val_pairs = 0, eval_every = 20, threads = 0, keypoint_only_steps = 0;
  int train_eval_pairs = 0;  // 0: every training pair
  bool diagnose = false;
  std::vector<std::string> eval_match_weights;
  int64_t steps = 100;
  uint64_t seed = 9;
};

int Run(const Flags& flags, NoctuaConfig config) {
  auto fail = [](const Status& s) { return ReportFatal("learning_curve", s); };
  if (flags.threads > 0) at::set_num_threads(flags.threads);
  StatusOr<Method> method = ParseMethod(flags.method);
  if (!method.ok()) return fail(method.status());
  const MethodInfo& info = GetMethodInfo(*method);
  if (info.num_stages != 1) {
    return fail(InvalidArgumentError(
        fmt::format("--method {}: learning_curve trains single-stage methods", info.name)));
  }
  StatusOr<CameraMounting> mount = config.camera.Mounting();
  if (!mount.ok()) return fail(mount.status());
  StatusOr<UtiasDataset> dataset = ReadUtiasDataset(flags.data);
  if (!dataset.ok()) return fail(dataset.status());
  StatusOr<Manifest> manifest = ReadManifest(flags.manifest);
  if (!manifest.ok()) return fail(manifest.status());
  if (manifest->train.size() < static_cast<size_t>(flags.train_pairs) ||
      manifest->test.size() < static_cast<size_t>(flags.val_pairs)) {
    return fail(InvalidArgumentError(fmt::format(
        "the manifest has {} train and {} test pairs: fewer than --train-pairs / --val-pairs",
        manifest->train.size(), manifest->test.size())));
  }
  LoaderOptions lo = config.data.loader;
  lo.workers = 0;
  lo.shuffle = false;
  std::vector<Sample> train(manifest->train.begin(),
                            manifest->train.begin() + flags.train_pairs);
  std::vector<Sample> val(manifest->test.begin(), manifest->test.begin() + flags.val_pairs);
  auto train_loader = PairLoader::Create(*dataset, train, lo, config.data.sgbm);
  if (!train_loader.ok()) return fail(train_loader.status());
  std::unique_ptr<PairLoader> val_loader;
  if (!val.empty()) {
    auto v = PairLoader::Create(*dataset, val, lo, config.data.sgbm);
    if (!v.ok()) return fail(v.status());
    val_loader = std::move(*v);
  }

  StatusOr<at::Device> device = ParseDevice(flags.device);
  if (!device.ok()) return fail(device.status());
  StatusOr<ModelBundle> bundle =
      CreateModelBundle(*method, config, *device, /*for_training=*/true, flags.seed);
  if (!bundle.ok()) return fail(bundle.status());
  if (!flags.init.empty()) {
    StatusOr<Checkpoint> ck = ReadCheckpoint(flags.init);
    if (!ck.ok()) return fail(ck.status());
    if (Status s = LoadBundle(*ck, &*bundle); !s.ok()) return fail(s);
  }
  StatusOr<std::unique_ptr<StageTrainer>> trainer = StageTrainer::Create(&*bundle, 0, config);
  if (!trainer.ok()) return fail(trainer.status());

  std::ofstream log;
  if (!flags.json.empty()) log.open(flags.json, std::ios::app);
  const Clock::time_point t0 = Clock::now();
  auto seconds = [&]() { return std::chrono::duration<double>(Clock::now() - t0).count(); };
  // The training pairs an evaluation localizes: the first --train-eval-pairs of them.
  const size_t train_eval = flags.train_eval_pairs > 0
      ? std::min(train.size(), static_cast<size_t>(flags.train_eval_pairs))
      : train.size();
  auto evaluate = [&](int64_t step) -> Status {
    const double t_eval = seconds();
    NOCTUA_ASSIGN_OR_RETURN(SetEvaluation tr,
                            EvaluateSet(*bundle, **train_loader, train_eval, config, *mount));
    nlohmann::json j = {{"step", step}, {"seconds", t_eval}, {"train", tr.Json()}};
    std::string line = fmt::format(
        "eval step {:4d} {:6.0f} s  train: success {:5.1f} % med dt {:.3f} m med dyaw {:.2f} deg "
        "inliers {:5.1f} match med {:5.2f} px <2px {:4.1f} %",
        step, t_eval, 100.0 * j["train"]["success_rate"].get<double>(),
        j["train"]["median_translation_m"].get<double>(), j["train"]["median_yaw_deg"].get<double>(),
        j["train"]["mean_inliers"].get<double>(), j["train"]["median_match_error_px"].get<double>(),
        100.0 * j["train"]["matches_within_2px"].get<double>());
    if (val_loader) {
      NOCTUA_ASSIGN_OR_RETURN(SetEvaluation v,
                              EvaluateSet(*bundle, *val_loader, val.size(), config, *mount));
      j["val"] = v.Json();
      line += fmt::format("  val: success {:5.1f} % med dt {:.3f} m match med {:5.2f} px",
                          100.0 * j["val"]["success_rate"].get<double>(),
                          j["val"]["median_translation_m"].get<double>(),
                          j["val"]["median_match_error_px"].get<double>());
    }
    // The same networks with RANSAC weighing the matches otherwise (inference.match_weights),
    // on the held-out pairs (the training pairs when there are none): "val" or "train".
    for (const std::string& w : flags.eval_match_weights) {
      if (w == config.inference.match_weights) continue;
      NoctuaConfig c = config;
      c.inference.match_weights = w;
      NOCTUA_RETURN_IF_ERROR(c.inference.Validate());
      PairLoader& loader = val_loader ? *val_loader : **train_loader;
      const char* set = val_loader ? "val" : "train";
      NOCTUA_ASSIGN_OR_RETURN(
          SetEvaluation e, EvaluateSet(*bundle, loader, val_loader ? val.size() : train_eval,
                                       c, *mount));
      nlohmann::json& jw = j["match_weights"][w][set];
      jw = e.Json();
      line += fmt::format("\n  match weights {}: {} success {:5.1f} % med dt {:.3f} m", w, set,
                          100.0 * jw["success_rate"].get<double>(),
                          jw["median_translation_m"].get<double>());
    }
    if (flags.diagnose) {
      NOCTUA_ASSIGN_OR_RETURN(PairBatch first, (*train_loader)->Read({0}));
      j["diagnosis"] = Diagnose(*bundle, first, config);
      NOCTUA_ASSIGN_OR_RETURN(j["diagnosis"]["gradient_balance"],
                              GradientBalance(*bundle, first, config));
      line += "\n  diagnosis " + j["diagnosis"].dump();
    }
    std::printf("%s\n", line.c_str());
    std::fflush(stdout);
    if (log) log << j.dump() << "\n" << std::flush;
    return Status::Ok();
  };

  if (Status s = evaluate(0); !s.ok()) return fail(s);
  std::vector<size_t> order;
  size_t cursor = 0;
  int64_t epoch = 0;
  const size_t batch = static_cast<size_t>(config.train.batch_size);
  for (int64_t step = 1; step <= flags.steps; ++step) {
    std::vector<size_t> idx;
    while (idx.size() < batch) {
      if (cursor >= order.size()) {
        order = EpochOrder(train.size(), true, config.train.seed, epoch++);
        cursor = 0;
      }
      idx.push_back(order[cursor++]);
    }
    StatusOr<PairBatch> b = (*train_loader)->Read(idx);
    if (!b.ok()) return fail(b.status());
    (*trainer)->ZeroGrad();
    const bool pose = step > flags.keypoint_only_steps;
    StatusOr<StepLosses> l = (*trainer)->ForwardBackward(*b, pose);
    if (!l.ok()) return fail(l.status().WithContext(fmt::format("step {}", step)));
    if (l->has_gradient) (*trainer)->Step();
    nlohmann::json j = {{"step", step},
                        {"seconds", seconds()},
                        {"usable", l->usable_pairs},
                        {"inliers", l->mean_inliers},
                        {"supervised", l->mean_supervised},
                        {"losses", l->terms},
                        {"total", l->total}};
    std::string terms;
    for (const auto& [k, v] : l->terms) terms += fmt::format(" {} {:.4g}", k, v);
    std::printf("step %4lld usable %lld/%zu inliers %.1f supervised %.1f%s\n",
                static_cast<long long>(step), static_cast<long long>(l->usable_pairs), batch,
                l->mean_inliers, l->mean_supervised, terms.c_str());
    std::fflush(stdout);
    if (log) log << j.dump() << "\n" << std::flush;
    if (step % flags.eval_every == 0 || step == flags.steps) {
      if (Status s = evaluate(step); !s.ok()) return fail(s);
    }
  }
  if (!flags.save.empty()) {
    Checkpoint ck;
    ck.meta.method = std::string(info.name);
    SaveBundle(*bundle, &ck);
    if (Status s = WriteCheckpoint(flags.save, ck); !s.ok()) return fail(s);
  }
  return 0;
}

}  // namespace
}  // namespace noctua

int main(int argc, char** argv) {
  using namespace noctua;
  CLI::App app{"learning_curve: train a learned method on a few pairs and follow how well it "
               "localizes them (and held-out pairs)"};
  CommonFlags common;
  AddCommonFlags(&app, &common);
  Flags f;
  app.add_option("--data", f.data, "UTIAS-layout dataset")->required();
  app.add_option("--manifest", f.manifest, "its manifest")->required();
  app.add_option("--method", f.method, "a single-stage learned method");
  app.add_option("--train-pairs", f.train_pairs, "the first N pairs of the train split");
  app.add_option("--train-eval-pairs", f.train_eval_pairs,
                 "evaluations localize the first N training pairs (0: all of them)");
  app.add_option("--val-pairs", f.val_pairs, "the first N pairs of the test split (held out)");
  app.add_option("--steps", f.steps, "optimiser steps");
  app.add_option("--eval-every", f.eval_every, "steps between evaluations");
  app.add_option("--json", f.json, "append JSON lines (steps and evaluations) to this file");
  app.add_option("--init", f.init, "start from this checkpoint's networks");
  app.add_option("--save", f.save, "write the trained networks to this checkpoint");
  app.add_option("--keypoint-only-steps", f.keypoint_only_steps,
                 "steps of the keypoint-only warm-up (the pose loss off)");
  app.add_option("--eval-match-weights", f.eval_match_weights,
                 "also evaluate the held-out pairs (or, without any, the training pairs) with "
                 "these inference.match_weights (scores, zncc, uniform)");
  app.add_flag("--diagnose", f.diagnose, "at each evaluation, examine the matcher on pair 0");
  app.add_option("--seed", f.seed, "network initialisation seed");
  app.add_option("--threads", f.threads, "intra-op threads (0: libtorch's default)");
  app.add_option("--device", f.device, "cpu, cuda or cuda:N")->capture_default_str();
  NOCTUA_CLI_PARSE(app, argc, argv);
  StatusOr<NoctuaConfig> config = SetUpProcess(common, "learning_curve");
  if (!config.ok()) return ReportFatal("learning_curve", config.status());
  return Run(f, *config);
}
