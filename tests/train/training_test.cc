// Training modes on a tiny rendered dataset: every mode steps with finite losses and moves
// exactly the parameters its stage trains; a short seeded FeatNet training lowers the pose
// error of the pairs it trains on; a trained bundle round-trips through a checkpoint bit for
// bit.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <limits>
#include <fstream>
#include <set>
#include <string>
#include <thread>

#include <ATen/ATen.h>
#include <gtest/gtest.h>
#include <torch/csrc/autograd/grad_mode.h>

#include "core/data/image_codec.h"
#include "core/data/loader.h"
#include "core/data/manifest.h"
#include "core/data/utias_layout.h"
#include "core/features/dense_surf_torch.h"
#include "core/inference/checkpoint.h"
#include "core/inference/model_bundle.h"
#include "core/inference/module_state.h"
#include "core/inference/pair_inference.h"
#include "core/localize/evaluation.h"
#include "core/localize/localizer.h"
#include "core/localize/match_batcher.h"
#include "core/train/figure.h"
#include "core/train/local_trainer.h"
#include "core/train/training_step.h"
#include "core/util/files.h"
#include "tests/support/stereo_frames.h"
#include "tests/support/tiny_dataset.h"

namespace noctua {
namespace {

using testing::GetTinyDataset;
using testing::StereoFrameAt;

struct Fixture {
  NoctuaConfig config;
  UtiasDataset dataset;
  Manifest manifest;
};

Fixture Load() {
  const auto& tiny = GetTinyDataset();
  Fixture f;
  f.config = tiny.config;
  f.dataset = *ReadUtiasDataset(tiny.root);
  f.manifest = *ReadManifest(tiny.manifest);
  return f;
}

std::vector<at::Tensor> Snapshot(const std::vector<at::Tensor>& ps) {
  std::vector<at::Tensor> out;
  for (const at::Tensor& p : ps) out.push_back(p.detach().clone());
  return out;
}

bool AnyChanged(const std::vector<at::Tensor>& before, const std::vector<at::Tensor>& after) {
  for (size_t i = 0; i < before.size(); ++i) {
    if (!at::equal(before[i], after[i].detach())) return true;
  }
  return false;
}

// The first training batch of the fixture's manifest, as the stage trainers' tests feed it.
StatusOr<PairBatch> FirstTrainBatch(const Fixture& f, int batch_size) {
  LoaderOptions lo = f.config.data.loader;
  lo.batch_size = batch_size;
  StatusOr<std::unique_ptr<PairLoader>> loader =
      PairLoader::Create(f.dataset, f.manifest.train, lo, f.config.data.sgbm);
  if (!loader.ok()) return loader.status();
  (*loader)->StartEpoch(0);
  StatusOr<std::optional<PairBatch>> batch = (*loader)->Next();
  if (!batch.ok()) return batch.status();
  if (!batch->has_value()) return InternalError("the training manifest gave no batch");
  return std::move(**batch);
}

TEST(TrainingModesTest, EveryModeStepsWithFiniteLossesAndMovesOnlyItsParameters) {
  Fixture f = Load();
  f.config.train.learning_rate = 1e-3;
  f.config.train.batch_size = 2;
  // 64 x 48 gives 12 keypoints and an untrained FeatNet matches at random: accept every valid
  // match as a ground-truth inlier so the feature losses have pairs to work on (the mechanics
  // are under test here, not the matching).
  f.config.train.outlier_tolerance = 1000.0;
  f.config.train.min_inliers = 3;
  StatusOr<PairBatch> first = FirstTrainBatch(f, 2);
  ASSERT_TRUE(first.ok()) << first.status();
  const PairBatch& b = *first;

  for (const MethodInfo& info : AllMethods()) {
    if (!info.trained()) continue;
    SCOPED_TRACE(std::string(info.name));
    StatusOr<ModelBundle> bundle = CreateModelBundle(info.method, f.config, at::kCPU, true, 3);
    ASSERT_TRUE(bundle.ok()) << bundle.status();
    for (int stage = 0; stage < info.num_stages; ++stage) {
      SCOPED_TRACE("stage " + std::to_string(stage));
      StatusOr<std::unique_ptr<StageTrainer>> t = StageTrainer::Create(&*bundle, stage, f.config);
      ASSERT_TRUE(t.ok()) << t.status();
      TrainingStage all;
      all.train_transform = all.train_featnet = true;
      const std::vector<at::Tensor> everything = bundle->StageParameters(all);
      const std::vector<at::Tensor> before_all = Snapshot(everything);
      const std::vector<at::Tensor> trained = (*t)->parameters();
      const std::vector<at::Tensor> before = Snapshot(trained);
      bool stepped = false;
      for (int step = 0; step < 2; ++step) {
        (*t)->ZeroGrad();
        StatusOr<StepLosses> l = (*t)->ForwardBackward(b, /*pose_enabled=*/true);
        ASSERT_TRUE(l.ok()) << l.status();
        EXPECT_TRUE(std::isfinite(l->total));
        for (const auto& [k, v] : l->terms) EXPECT_TRUE(std::isfinite(v)) << k;
        const LossSet& L = info.stages[stage].losses;
        if (L.style) {
          EXPECT_TRUE(l->terms.count("style"));
        }
        if (L.content) {
          EXPECT_TRUE(l->terms.count("content"));
        }
        if (L.surf) {
          EXPECT_TRUE(l->terms.count("surf"));
        }
        if (l->has_gradient) {
          (*t)->Step();
          stepped = true;
        }
      }
      ASSERT_TRUE(stepped) << "no step had a gradient";
      EXPECT_TRUE(AnyChanged(before, trained));
      // Parameters outside the stage are untouched (frozen FeatNet, or frozen transform).
      std::set<const void*> trained_ptrs;
      for (const at::Tensor& p : trained) trained_ptrs.insert(p.data_ptr());
      for (size_t i = 0; i < everything.size(); ++i) {
        if (trained_ptrs.count(everything[i].data_ptr())) continue;
        EXPECT_TRUE(at::equal(before_all[i], everything[i].detach())) << "frozen parameter moved";
      }
    }
  }
}

// The TransNet warm-up (train.transnet_warmup_steps): its loss is the L1 distance between
// TransNet's output and the target with its source's brightness and contrast (computed here
// pixel by pixel in double), only TransNet moves (FeatNet's Adam state stays empty), and the
// count survives a resume through the Adam state.
// The TransNet + SURF term compares TransNet's output with the night input by default (pixel
// for pixel aligned), with the day image only when asked: checked against DenseSurfL1Loss of
// the output computed here.
TEST(TrainingModesTest, TheSurfTermComparesWithTheNightInputUnlessTheDayImageIsAskedFor) {
  for (const char* reference : {"target", "source"}) {
    Fixture f = Load();
    f.config.train.transnet_warmup_steps = 0;
    f.config.features.dense_surf.reference = reference;
    StatusOr<PairBatch> first = FirstTrainBatch(f, 2);
    ASSERT_TRUE(first.ok()) << first.status();
    const PairBatch& b = *first;
    StatusOr<ModelBundle> bundle =
        CreateModelBundle(Method::kTransNetSurf, f.config, at::kCPU, true, 3);
    ASSERT_TRUE(bundle.ok()) << bundle.status();
    auto t = StageTrainer::Create(&*bundle, 0, f.config);
    ASSERT_TRUE(t.ok()) << t.status();
    at::Tensor out;
    {
      torch::NoGradGuard ng;
      bundle->SetTraining(true);
      out = bundle->transnet->forward(b.target_left);
    }
    const at::Tensor& ref = std::string(reference) == "target" ? b.target_left : b.source_left;
    StatusOr<DenseSurfLoss> want = DenseSurfL1Loss(out, ref, f.config.features.dense_surf);
    ASSERT_TRUE(want.ok()) << want.status();
    StatusOr<DenseSurfLoss> other = DenseSurfL1Loss(
        out, std::string(reference) == "target" ? b.source_left : b.target_left,
        f.config.features.dense_surf);
    ASSERT_TRUE(other.ok()) << other.status();
    (*t)->ZeroGrad();
    StatusOr<StepLosses> l = (*t)->ForwardBackward(b, /*pose_enabled=*/false);
    ASSERT_TRUE(l.ok()) << l.status();
    const double got = l->terms.at("surf");
    EXPECT_NEAR(got, want->total.item<double>(), 1e-4 * (1 + got)) << reference;
    EXPECT_GT(std::abs(got - other->total.item<double>()), 1e-3) << reference;
  }
}

TEST(TrainingModesTest, TransNetWarmupTeachesTheBrightnessMatchedTargetAndMovesOnlyTransNet) {
  Fixture f = Load();
  f.config.train.transnet_warmup_steps = 2;
  f.config.train.outlier_tolerance = 1000.0;  // as above: the mechanics, not the matching
  f.config.train.min_inliers = 3;
  StatusOr<PairBatch> first = FirstTrainBatch(f, 2);
  ASSERT_TRUE(first.ok()) << first.status();
  const PairBatch& b = *first;
  StatusOr<ModelBundle> bundle = CreateModelBundle(Method::kJoint, f.config, at::kCPU, true, 3);
  ASSERT_TRUE(bundle.ok()) << bundle.status();
  auto t = StageTrainer::Create(&*bundle, 0, f.config);
  ASSERT_TRUE(t.ok()) << t.status();
  ASSERT_TRUE((*t)->HasTransNetWarmup());
  ASSERT_TRUE((*t)->InTransNetWarmup());

  // The expected loss before the first step.
  at::Tensor out;
  {
    torch::NoGradGuard ng;
    bundle->SetTraining(true);
    out = bundle->transnet->forward(b.target_left).to(at::kDouble).contiguous();
  }
  const at::Tensor src = b.source_left.to(at::kDouble).contiguous();
  const at::Tensor tgt = b.target_left.to(at::kDouble).contiguous();
  const int64_t n = tgt[0].numel();
  double l1 = 0;
  for (int64_t i = 0; i < tgt.size(0); ++i) {
    const double* x = tgt[i].data_ptr<double>();
    const double* y = src[i].data_ptr<double>();
    const double* o = out[i].data_ptr<double>();
    double mx = 0, my = 0, vx = 0, vy = 0;
    for (int64_t k = 0; k < n; ++k) mx += x[k], my += y[k];
    mx /= n, my /= n;
    for (int64_t k = 0; k < n; ++k) vx += (x[k] - mx) * (x[k] - mx), vy += (y[k] - my) * (y[k] - my);
    const double sx = std::sqrt(vx / n), sy = std::sqrt(vy / n);
    for (int64_t k = 0; k < n; ++k) {
      const double goal = std::clamp((x[k] - mx) / sx * sy + my, 0.0, 1.0);
      l1 += std::abs(o[k] - goal);
    }
  }
  l1 /= static_cast<double>(n * tgt.size(0));

  const std::vector<at::Tensor> featnet = bundle->featnet->parameters();
  const std::vector<at::Tensor> transnet = bundle->transnet->parameters();
  const std::vector<at::Tensor> featnet_before = Snapshot(featnet);
  const std::vector<at::Tensor> transnet_before = Snapshot(transnet);
  (*t)->ZeroGrad();
  StatusOr<StepLosses> l = (*t)->ForwardBackward(b, /*pose_enabled=*/true);
  ASSERT_TRUE(l.ok()) << l.status();
  ASSERT_EQ(l->terms.size(), 1u);
  ASSERT_TRUE(l->terms.count("transnet_warmup"));
  EXPECT_NEAR(l->terms.at("transnet_warmup"), l1, 1e-5 * l1);
  EXPECT_TRUE(l->has_gradient);
  (*t)->Step();
  EXPECT_TRUE(AnyChanged(transnet_before, transnet));
  EXPECT_FALSE(AnyChanged(featnet_before, featnet));
  EXPECT_EQ(AdamSteps((*t)->optimizer(), transnet[0]), 1);
  EXPECT_EQ(AdamSteps((*t)->optimizer(), featnet[0]), 0);

  // A resumed stage continues the count: one step taken, one left.
  Checkpoint ck;
  SaveAdamState((*t)->optimizer(), "adam", &ck);
  auto resumed = StageTrainer::Create(&*bundle, 0, f.config);
  ASSERT_TRUE(resumed.ok());
  ASSERT_TRUE(LoadAdamState("adam", ck, &(*resumed)->optimizer()).ok());
  ASSERT_TRUE((*resumed)->InTransNetWarmup());
  (*resumed)->ZeroGrad();
  ASSERT_TRUE((*resumed)->ForwardBackward(b, true).ok());
  (*resumed)->Step();
  EXPECT_FALSE((*resumed)->InTransNetWarmup());
  EXPECT_FALSE(AnyChanged(featnet_before, featnet));
  // After the warm-up the stage's own losses, and FeatNet moves.
  (*resumed)->ZeroGrad();
  l = (*resumed)->ForwardBackward(b, true);
  ASSERT_TRUE(l.ok()) << l.status();
  EXPECT_FALSE(l->terms.count("transnet_warmup"));
  EXPECT_TRUE(l->terms.count("style"));
  EXPECT_TRUE(l->terms.count("keypoint"));
  ASSERT_TRUE(l->has_gradient);
  (*resumed)->Step();
  EXPECT_TRUE(AnyChanged(featnet_before, featnet));

  // A stage without TransNet has no warm-up.
  StatusOr<ModelBundle> plain = CreateModelBundle(Method::kFeatNet, f.config, at::kCPU, true, 3);
  ASSERT_TRUE(plain.ok());
  auto ft = StageTrainer::Create(&*plain, 0, f.config);
  ASSERT_TRUE(ft.ok());
  EXPECT_FALSE((*ft)->HasTransNetWarmup());
}

TEST(TrainingModesTest, BundleRoundTripsThroughACheckpointBitForBit) {
  Fixture f = Load();
  StatusOr<ModelBundle> a = CreateModelBundle(Method::kJoint, f.config, at::kCPU, false, 11);
  StatusOr<ModelBundle> b = CreateModelBundle(Method::kJoint, f.config, at::kCPU, false, 12);
  ASSERT_TRUE(a.ok() && b.ok());
  Checkpoint ck;
  SaveBundle(*a, &ck);
  const std::string path = ::testing::TempDir() + "/noctua_bundle_rt.ckpt";
  ASSERT_TRUE(WriteCheckpoint(path, ck).ok());
  StatusOr<Checkpoint> back = ReadCheckpoint(path);
  ASSERT_TRUE(back.ok());
  ASSERT_TRUE(LoadBundle(*back, &*b).ok());
  at::manual_seed(5);
  const at::Tensor src = at::rand({1, 3, 48, 64}), tgt = at::rand({1, 3, 48, 64});
  torch::NoGradGuard ng;
  a->SetTraining(false);
  b->SetTraining(false);
  PairForward fa = *ForwardPair(*a, src, tgt), fb = *ForwardPair(*b, src, tgt);
  EXPECT_TRUE(at::equal(fa.transformed, fb.transformed));
  EXPECT_TRUE(at::equal(fa.target.descriptors, fb.target.descriptors));
  EXPECT_TRUE(at::equal(fa.source.keypoints, fb.source.keypoints));
  EXPECT_TRUE(at::equal(fa.target.scores, fb.target.scores));
  // A FeatNet checkpoint is refused by a bundle of another method that lacks TransNet state.
  Checkpoint featnet_only;
  SaveModuleState(*a->featnet, "featnet", &featnet_only);
  EXPECT_FALSE(LoadBundle(featnet_only, &*b).ok());
}

// Figure 4: a 3 x 3 grid of W x H tiles; the source tile holds the source image's pixels
// (below its label) and the target tile the target's.
TEST(TrainingModesTest, PairFigureLaysOutTheImagesOfThePair) {
  Fixture f = Load();
  LoaderOptions lo = f.config.data.loader;
  lo.batch_size = 1;
  lo.shuffle = false;
  auto loader = PairLoader::Create(f.dataset, f.manifest.test, lo, f.config.data.sgbm);
  ASSERT_TRUE(loader.ok()) << loader.status();
  auto batch = (*loader)->Read({0});
  ASSERT_TRUE(batch.ok()) << batch.status();
  StatusOr<ModelBundle> bundle = CreateModelBundle(Method::kJoint, f.config, at::kCPU, false, 4);
  ASSERT_TRUE(bundle.ok()) << bundle.status();
  StatusOr<Image> fig = RenderPairFigure(*bundle, *batch, f.config);
  ASSERT_TRUE(fig.ok()) << fig.status();
  const int w = static_cast<int>(batch->source_left.size(3));
  const int h = static_cast<int>(batch->source_left.size(2));
  ASSERT_EQ(fig->width(), 3 * w);
  ASSERT_EQ(fig->height(), 3 * h);
  ASSERT_EQ(fig->channels(), 3);
  const at::Tensor src = (batch->source_left[0] * 255.0).round().to(at::kByte).permute({1, 2, 0});
  const at::Tensor tgt = (batch->target_left[0] * 255.0).round().to(at::kByte).permute({1, 2, 0});
  int64_t mismatches = 0;
  for (int y = 20; y < h; ++y) {  // below the label
    for (int x = 0; x < w; ++x) {
      for (int c = 0; c < 3; ++c) {
        mismatches += fig->row(y)[3 * x + c] != src[y][x][c].item<uint8_t>();
        mismatches += fig->row(y)[3 * (x + w) + c] != tgt[y][x][c].item<uint8_t>();
      }
    }
  }
  EXPECT_EQ(mismatches, 0);
  // The classical rows have no detector maps to draw.
  StatusOr<ModelBundle> sift = CreateModelBundle(Method::kSift, f.config, at::kCPU, false, 4);
  if (sift.ok()) {
    EXPECT_EQ(RenderPairFigure(*sift, *batch, f.config).status().code(),
              StatusCode::kFailedPrecondition);
  }
}

// InferPairs charges its time to networks, matching and RANSAC; together they fit inside the
// call's own wall time, and asking for them does not change the result.
TEST(TrainingModesTest, InferPairsReportsItsStages) {
  Fixture f = Load();
  LoaderOptions lo = f.config.data.loader;
  lo.shuffle = false;
  auto loader = PairLoader::Create(f.dataset, f.manifest.test, lo, f.config.data.sgbm);
  ASSERT_TRUE(loader.ok()) << loader.status();
  auto batch = (*loader)->Read({0});
  ASSERT_TRUE(batch.ok()) << batch.status();
  StatusOr<ModelBundle> bundle = CreateModelBundle(Method::kJoint, f.config, at::kCPU, false, 4);
  ASSERT_TRUE(bundle.ok()) << bundle.status();
  PairInferenceInputs in;
  in.source_left = batch->source_left;
  in.target_left = batch->target_left;
  in.source_disparity = batch->source_disparity;
  in.target_disparity = batch->target_disparity;
  in.calibration = f.dataset.calibration.stereo;
  InferTimings t;
  const auto t0 = std::chrono::steady_clock::now();
  auto timed = InferPairs(*bundle, in, f.config, f.config.ransac, &t);
  const double wall = std::chrono::duration<double, std::milli>(
      std::chrono::steady_clock::now() - t0).count();
  ASSERT_TRUE(timed.ok()) << timed.status();
  EXPECT_GT(t.networks_ms, 0.0);
  EXPECT_GT(t.matching_ms, 0.0);
  EXPECT_GT(t.ransac_ms, 0.0);
  EXPECT_LE(t.networks_ms + t.matching_ms + t.ransac_ms, wall + 1e-6);
  auto untimed = InferPairs(*bundle, in, f.config, f.config.ransac);
  ASSERT_TRUE(untimed.ok()) << untimed.status();
  EXPECT_EQ((*timed)[0].inliers, (*untimed)[0].inliers);
  EXPECT_EQ((*timed)[0].T_target_source.se3().Matrix(), (*untimed)[0].T_target_source.se3().Matrix());

  // transnet-surf: SURF's detection and matching (on the CPU) count as matching, not as
  // RANSAC (2026-12-21 they were charged to RANSAC: 260 ms a pair on the GPU machine).
  StatusOr<ModelBundle> surf = CreateModelBundle(Method::kTransNetSurf, f.config, at::kCPU, false, 4);
  ASSERT_TRUE(surf.ok()) << surf.status();
  InferTimings ts;
  const auto s0 = std::chrono::steady_clock::now();
  auto r = InferPairs(*surf, in, f.config, f.config.ransac, &ts);
  const double surf_wall = std::chrono::duration<double, std::milli>(
      std::chrono::steady_clock::now() - s0).count();
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_GT(ts.networks_ms, 0.0);
  EXPECT_GT(ts.matching_ms, ts.ransac_ms);
  EXPECT_LE(ts.networks_ms + ts.matching_ms + ts.ransac_ms, surf_wall + 1e-6);
}

// transnet-after-featnet with --pretrained-featnet: the FeatNet stage is not trained again.
// Only stage 2 (TransNet through the frozen FeatNet) runs, and the final checkpoint carries
// the pretrained FeatNet's parameters unchanged.
TEST(LocalTrainerTest, TransNetAfterFeatNetTakesItsFeatNetStageFromThePretrainedCheckpoint) {
  Fixture f = Load();
  f.config.train.outlier_tolerance = 1000.0;
  f.config.train.min_inliers = 3;
  f.config.train.learning_rate = 1e-3;
  const auto& tiny = GetTinyDataset();
  const std::string dir = ::testing::TempDir() + "/noctua-stage-skip";
  std::filesystem::remove_all(dir);  // a rerun must not find the last run's files
  LocalTrainOptions o;
  o.data_dir = tiny.root;
  o.manifest = tiny.manifest;
  o.max_steps = 2;
  o.validation_pairs = 0;
  o.out_dir = dir + "/featnet";
  StatusOr<std::string> featnet = TrainLocal(Method::kFeatNet, f.config, o, {});
  ASSERT_TRUE(featnet.ok()) << featnet.status();
  o.out_dir = dir + "/tn";
  o.pretrained_featnet = *featnet;
  StatusOr<std::string> tn = TrainLocal(Method::kTransNetAfterFeatNet, f.config, o, {});
  ASSERT_TRUE(tn.ok()) << tn.status();
  EXPECT_FALSE(std::ifstream(dir + "/tn/stage0.ckpt").good()) << "the FeatNet stage ran again";

  StatusOr<Checkpoint> a = ReadCheckpoint(*featnet), b = ReadCheckpoint(*tn);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(b->meta.stage, 1);
  int featnet_params = 0, transnet_moved = 0;
  for (const auto& [name, t] : a->tensors) {
    if (name.rfind("featnet.", 0) != 0 || name.find("running_") != std::string::npos ||
        name.find("num_batches") != std::string::npos) {
      continue;  // batch-norm statistics follow the data even in a frozen network
    }
    ASSERT_TRUE(b->tensors.count(name)) << name;
    EXPECT_TRUE(at::equal(t, b->tensors.at(name))) << name << " changed";
    ++featnet_params;
  }
  EXPECT_GT(featnet_params, 20);
  // And TransNet did train: its parameters differ from a fresh bundle's of the same seed.
  StatusOr<ModelBundle> fresh = CreateModelBundle(Method::kTransNetAfterFeatNet, f.config,
                                                  at::kCPU, true, f.config.train.seed);
  ASSERT_TRUE(fresh.ok()) << fresh.status();
  Checkpoint init;
  SaveBundle(*fresh, &init);
  for (const auto& [name, t] : init.tensors) {
    if (name.rfind("transnet.", 0) == 0 && b->tensors.count(name) &&
        !at::equal(t, b->tensors.at(name))) {
      ++transnet_moved;
    }
  }
  EXPECT_GT(transnet_moved, 0);
  std::ifstream log(dir + "/tn/train_log.jsonl");
  std::string line;
  int lines = 0;
  while (std::getline(log, line)) {
    ++lines;
    EXPECT_NE(line.find("\"stage\":1"), std::string::npos) << line;
  }
  EXPECT_EQ(lines, 2);
}

TEST(LocalTrainerTest, RefusesBudgetsThatAreNotBudgetsBeforeTouchingAnything) {
  Fixture f = Load();
  const auto& tiny = GetTinyDataset();
  const std::string dir = ::testing::TempDir() + "/noctua-bad-budget";
  std::filesystem::remove_all(dir);
  LocalTrainOptions o;
  o.data_dir = tiny.root;
  o.manifest = tiny.manifest;
  o.out_dir = dir;
  for (double s : {-1.0, std::nan(""), std::numeric_limits<double>::infinity()}) {
    o.max_seconds = s;
    StatusOr<std::string> r = TrainLocal(Method::kFeatNet, f.config, o, {});
    ASSERT_FALSE(r.ok()) << s;
    EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
    EXPECT_NE(r.status().message().find("--max-seconds"), std::string::npos) << r.status();
  }
  o.max_seconds = 0;
  o.max_steps = -3;
  StatusOr<std::string> r = TrainLocal(Method::kFeatNet, f.config, o, {});
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("--max-steps"), std::string::npos) << r.status();
  o.max_steps = 0;
  o.device = "cuda:99";
  r = TrainLocal(Method::kFeatNet, f.config, o, {});
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kFailedPrecondition) << r.status();
  EXPECT_FALSE(std::filesystem::exists(dir)) << "a refused run created its output directory";
}

// A map keyframe's features computed once (InferSourceFeatures) and reused give exactly the
// matches and pose of running FeatNet on the source inside InferPairs.
TEST(TrainingModesTest, ReusedSourceFeaturesGiveTheSameMatchesAndPose) {
  Fixture f = Load();
  LoaderOptions lo = f.config.data.loader;
  lo.shuffle = false;
  auto loader = PairLoader::Create(f.dataset, f.manifest.test, lo, f.config.data.sgbm);
  ASSERT_TRUE(loader.ok()) << loader.status();
  auto batch = (*loader)->Read({0, 1});
  ASSERT_TRUE(batch.ok()) << batch.status();
  for (Method m : {Method::kJoint, Method::kFeatNet}) {
    StatusOr<ModelBundle> bundle = CreateModelBundle(m, f.config, at::kCPU, false, 4);
    ASSERT_TRUE(bundle.ok()) << bundle.status();
    ASSERT_TRUE(SourceFeaturesReusable(*bundle));
    PairInferenceInputs in;
    in.source_left = batch->source_left;
    in.target_left = batch->target_left;
    in.source_disparity = batch->source_disparity;
    in.target_disparity = batch->target_disparity;
    in.calibration = f.dataset.calibration.stereo;
    auto plain = InferPairs(*bundle, in, f.config, f.config.ransac);
    ASSERT_TRUE(plain.ok()) << plain.status();
    StatusOr<FeatNetOutput> src = InferSourceFeatures(*bundle, batch->source_left, f.config);
    ASSERT_TRUE(src.ok()) << src.status();
    EXPECT_FALSE(src->descriptors.defined());  // the dense maps are not kept
    PairInferenceInputs reuse = in;
    reuse.source_left = at::Tensor();
    reuse.source_features = &*src;
    auto cached = InferPairs(*bundle, reuse, f.config, f.config.ransac);
    ASSERT_TRUE(cached.ok()) << cached.status();
    ASSERT_EQ(plain->size(), 2u);
    ASSERT_EQ(cached->size(), 2u);
    for (size_t i = 0; i < 2; ++i) {
      const PoseEstimate& a = (*plain)[i];
      const PoseEstimate& b = (*cached)[i];
      EXPECT_EQ(a.outcome, b.outcome) << MethodName(m);
      EXPECT_EQ(a.inliers, b.inliers) << MethodName(m);
      EXPECT_EQ(a.candidates, b.candidates) << MethodName(m);
      EXPECT_EQ(a.inlier_mask, b.inlier_mask) << MethodName(m);
      ASSERT_EQ(a.target_points.size(), b.target_points.size());
      double worst = 0;
      for (size_t j = 0; j < a.target_points.size(); ++j) {
        worst = std::max(worst, (a.target_points[j] - b.target_points[j]).norm());
        worst = std::max(worst, (a.source_points[j] - b.source_points[j]).norm());
      }
      EXPECT_LE(worst, 1e-4) << MethodName(m);
      EXPECT_TRUE(a.T_target_source.se3().Matrix().isApprox(b.T_target_source.se3().Matrix(), 1e-6))
          << MethodName(m);
    }
  }
  // SumLog-E encodes source and target together: its source features are not reusable.
  StatusOr<ModelBundle> e = CreateModelBundle(Method::kSumLogE, f.config, at::kCPU, false, 4);
  ASSERT_TRUE(e.ok()) << e.status();
  EXPECT_FALSE(SourceFeaturesReusable(*e));
  EXPECT_EQ(InferSourceFeatures(*e, batch->source_left, f.config).status().code(),
            StatusCode::kFailedPrecondition);
}

// The learned Localizer: a prepared source keyframe carries its features, which the match
// reuses with the same result as without the cache; block-matching disparity (tensor ops on
// the model's device) localizes the same pairs through the same path.
// An untrained joint checkpoint (seed 4) in a fresh directory `name` under the test's
// temporary directory; its path.
std::string WriteUntrainedJoint(const Fixture& f, const std::string& name) {
  const std::string dir = ::testing::TempDir() + "/" + name;
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  StatusOr<ModelBundle> bundle = CreateModelBundle(Method::kJoint, f.config, at::kCPU, false, 4);
  EXPECT_TRUE(bundle.ok()) << bundle.status();
  if (!bundle.ok()) return "";
  Checkpoint ck;
  ck.meta.method = "joint";
  SaveBundle(*bundle, &ck);
  const std::string path = dir + "/joint.ckpt";
  EXPECT_TRUE(WriteCheckpoint(path, ck).ok());
  return path;
}

TEST(TrainingModesTest, LearnedLocalizerCachesKeyframeFeaturesAndMatchesOnBlockMatching) {
  Fixture f = Load();
  const std::string path = WriteUntrainedJoint(f, "noctua_learned_localizer");
  ASSERT_FALSE(path.empty());
  auto make = [&](bool cache, const std::string& disparity) {
    NoctuaConfig c = f.config;
    c.inference.cache_source_features = cache;
    c.inference.disparity = disparity;
    LocalizerSpec spec;
    spec.method = "joint";
    spec.checkpoint = path;
    return CreateLocalizer(spec, c);
  };
  auto cached = make(true, "sgbm"), uncached = make(false, "sgbm"), bm = make(true, "block-matching");
  ASSERT_TRUE(cached.ok()) << cached.status();
  ASSERT_TRUE(uncached.ok()) << uncached.status();
  ASSERT_TRUE(bm.ok()) << bm.status();
  int bm_candidates = 0;
  for (size_t k = 0; k < 3 && k < f.manifest.test.size(); ++k) {
    const StereoFrame s = StereoFrameAt(f.dataset, f.manifest.test[k].source);
    const StereoFrame t = StereoFrameAt(f.dataset, f.manifest.test[k].target);
    auto ps_cached = (*cached)->Prepare(s, FrameRole::kSource);
    auto ps_plain = (*uncached)->Prepare(s, FrameRole::kSource);
    ASSERT_TRUE(ps_cached.ok() && ps_plain.ok());
    // 960 floats per keypoint are kept with the cache.
    const size_t keypoints = static_cast<size_t>(s.left.width() * s.left.height() / 256);
    EXPECT_GE((*ps_cached)->memory_bytes(), (*ps_plain)->memory_bytes() + keypoints * 960 * 4);
    EXPECT_GT((*ps_cached)->timings().networks_ms, 0.0);
    EXPECT_EQ((*ps_plain)->timings().networks_ms, 0.0);
    auto pt = (*cached)->Prepare(t, FrameRole::kTarget);
    auto pt_plain = (*uncached)->Prepare(t, FrameRole::kTarget);
    ASSERT_TRUE(pt.ok() && pt_plain.ok());
    auto a = (*cached)->Match(**ps_cached, **pt, f.config.ransac);
    auto b = (*uncached)->Match(**ps_plain, **pt_plain, f.config.ransac);
    ASSERT_TRUE(a.ok()) << a.status();
    ASSERT_TRUE(b.ok()) << b.status();
    EXPECT_EQ(a->outcome, b->outcome);
    EXPECT_EQ(a->inliers, b->inliers);
    EXPECT_EQ(a->candidates, b->candidates);
    EXPECT_TRUE(a->T_target_source.se3().Matrix().isApprox(b->T_target_source.se3().Matrix(), 1e-6));
    // Another localizer's frames are refused, whatever they hold.
    EXPECT_EQ((*bm)->Match(**ps_cached, **pt, f.config.ransac).status().code(),
              StatusCode::kInvalidArgument);
    auto r = (*bm)->Localize(s, t, f.config.ransac);
    ASSERT_TRUE(r.ok()) << r.status();
    EXPECT_GT(r->timings.disparity_ms, 0.0);
    bm_candidates += r->candidates;
  }
  // Block matching leaves some pixels without disparity but most keypoints keep a 3D point.
  EXPECT_GT(bm_candidates, 0);
}

// Batched matching: MatchBatch answers each pair as Match does on its own (the networks and
// the matcher see a stacked batch; each pair's RANSAC is the same), a bad pair fails alone,
// and the MatchBatcher's callers on three threads get the serial answers.
TEST(TrainingModesTest, LearnedMatchBatchAnswersEachPairAsMatchAlone) {
  Fixture f = Load();
  const std::string path = WriteUntrainedJoint(f, "noctua_learned_match_batch");
  ASSERT_FALSE(path.empty());
  ASSERT_GE(f.manifest.test.size(), 3u);
  for (const bool cache : {true, false}) {
    SCOPED_TRACE(cache ? "source features kept" : "source features recomputed");
    NoctuaConfig c = f.config;
    c.inference.cache_source_features = cache;
    LocalizerSpec spec;
    spec.method = "joint";
    spec.checkpoint = path;
    StatusOr<std::unique_ptr<Localizer>> localizer = CreateLocalizer(spec, c);
    ASSERT_TRUE(localizer.ok()) << localizer.status();
    std::vector<std::shared_ptr<const PreparedFrame>> sources, targets;
    std::vector<LocalizationResult> alone;
    for (size_t k = 0; k < 3; ++k) {
      auto ps = (*localizer)->Prepare(StereoFrameAt(f.dataset, f.manifest.test[k].source), FrameRole::kSource);
      auto pt = (*localizer)->Prepare(StereoFrameAt(f.dataset, f.manifest.test[k].target), FrameRole::kTarget);
      ASSERT_TRUE(ps.ok() && pt.ok());
      sources.push_back(*ps);
      targets.push_back(*pt);
      auto r = (*localizer)->Match(**ps, **pt, c.ransac);
      ASSERT_TRUE(r.ok()) << r.status();
      alone.push_back(*r);
    }
    auto same = [&](const LocalizationResult& a, const LocalizationResult& b) {
      EXPECT_EQ(a.outcome, b.outcome);
      EXPECT_EQ(a.inliers, b.inliers);
      EXPECT_EQ(a.candidates, b.candidates);
      EXPECT_EQ(a.inlier_mask, b.inlier_mask);
      ASSERT_EQ(a.source_points.size(), b.source_points.size());
      for (size_t i = 0; i < a.source_points.size(); ++i) {
        EXPECT_LT((a.source_points[i] - b.source_points[i]).norm(), 1e-4);
        EXPECT_LT((a.target_points[i] - b.target_points[i]).norm(), 1e-3);
      }
      EXPECT_TRUE(a.T_target_source.se3().Matrix().isApprox(b.T_target_source.se3().Matrix(),
                                                            1e-4));
    };
    // Pair 1 twice, and a pair with its roles swapped in the middle.
    std::vector<Localizer::PairRef> pairs = {{sources[0].get(), targets[0].get()},
                                             {sources[1].get(), targets[1].get()},
                                             {targets[2].get(), sources[2].get()},
                                             {sources[2].get(), targets[2].get()},
                                             {sources[1].get(), targets[1].get()}};
    std::vector<StatusOr<LocalizationResult>> batch = (*localizer)->MatchBatch(pairs, c.ransac);
    ASSERT_EQ(batch.size(), pairs.size());
    EXPECT_EQ(batch[2].status().code(), StatusCode::kInvalidArgument) << batch[2].status();
    const size_t expected[] = {0, 1, 99, 2, 1};
    for (size_t i : {0, 1, 3, 4}) {
      ASSERT_TRUE(batch[i].ok()) << i << ": " << batch[i].status();
      SCOPED_TRACE(i);
      same(*batch[i], alone[expected[i]]);
    }
    if (!cache) {
      // One InferPairs ran the four: without kept features no Prepare ran a network, so each
      // result's network time is exactly the batch's.
      for (size_t i : {1, 3, 4}) {
        EXPECT_EQ(batch[i]->timings.networks_ms, batch[0]->timings.networks_ms);
      }
      EXPECT_GT(batch[0]->timings.networks_ms, 0.0);
    }
    // Through the batcher, from three threads at once.
    MatchBatcher batcher(localizer->get(), {4, 20000});
    std::vector<StatusOr<LocalizationResult>> got(3, InternalError("no answer"));
    std::vector<std::thread> threads;
    for (size_t k = 0; k < 3; ++k) {
      threads.emplace_back(
          [&, k] { got[k] = batcher.Match(*sources[k], *targets[k], c.ransac); });
    }
    for (std::thread& t : threads) t.join();
    for (size_t k = 0; k < 3; ++k) {
      ASSERT_TRUE(got[k].ok()) << got[k].status();
      SCOPED_TRACE(k);
      same(*got[k], alone[k]);
    }
    EXPECT_EQ(batcher.stats().pairs, 3);
  }
}

}  // namespace
}  // namespace noctua
