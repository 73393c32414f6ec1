// Training teaches the networks what inference uses (docs/training.md, "Learning"), at a size
// where stereo depth works (256 x 192): ten FeatNet steps on one daylight pair make the
// localizer's own matches of that pair land nearer the truth, and the model as the service
// loads it (from the checkpoint file, its own disparity, the learned localizer) gives the
// same matches and pose as the training code's inference; the joint model's pose loss alone
// sends gradient into both TransNet and FeatNet.
//
// Daylight, because dusk does not move in what CI can afford: 16 steps on two pairs of this
// world at 19:30 went from 1.7 % to 1.3 % of matches within 2 px (median 55.8 -> 40.4 px).
// The full claim (training-set success from ~0 to most pairs, night, a held-out curve) needs
// more steps than CI can run on 2 cores: bench/train/learning_curve (docs/training.md).
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <numeric>
#include <vector>

#include <ATen/ATen.h>
#include <gtest/gtest.h>

#include "core/data/image_codec.h"
#include "core/data/loader.h"
#include "core/data/manifest.h"
#include "core/data/utias_layout.h"
#include "core/inference/checkpoint.h"
#include "core/inference/model_bundle.h"
#include "core/inference/pair_inference.h"
#include "core/localize/localizer.h"
#include "core/train/training_step.h"
#include "core/util/json_fields.h"
#include "tests/support/stereo_frames.h"
#include "tests/support/tiny_dataset.h"

namespace noctua {
namespace {

using testing::GetTinyDataset;
using testing::StereoFrameAt;
using testing::TinyDatasetOptions;

TinyDatasetOptions DayWorld() {
  TinyDatasetOptions o;
  o.width = 256;
  o.height = 192;
  o.runs = 3;
  o.frames = 10;
  o.train_pairs = 6;
  o.test_pairs = 2;
  o.seed = 5;
  o.first_repeat_hour = 12.5;  // daylight: what 10 CPU steps can move (dusk cannot, below)
  o.num_disparities = 48;      // the public range: 208 of 256 columns have disparity
  return o;
}

struct Quality {
  std::vector<double> errors_px;  // every match's distance to the truth
  int inliers = 0;                // RANSAC inliers over the pairs
  double WithinPx(double px) const {
    return errors_px.empty() ? 0
                             : static_cast<double>(std::count_if(
                                   errors_px.begin(), errors_px.end(),
                                   [px](double e) { return e < px; })) /
                                   static_cast<double>(errors_px.size());
  }
  double Median() const {
    std::vector<double> v = errors_px;
    std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
    return v[v.size() / 2];
  }
};

// The inference of InferPairs (eval mode, soft matcher, RANSAC) on the batch's pairs.
Quality Measure(ModelBundle& bundle, const PairBatch& b, const NoctuaConfig& config) {
  PairInferenceInputs in;
  in.source_left = b.source_left;
  in.target_left = b.target_left;
  in.source_disparity = b.source_disparity;
  in.target_disparity = b.target_disparity;
  in.calibration = *BatchCalibration(b.calibration);
  StatusOr<std::vector<PoseEstimate>> r = InferPairs(bundle, in, config, config.ransac);
  EXPECT_TRUE(r.ok()) << r.status();
  Quality q;
  if (!r.ok()) return q;
  const StereoCamera cam =
      *StereoCamera::Create(in.calibration, config.camera.min_depth, config.camera.max_depth);
  for (size_t i = 0; i < r->size(); ++i) {
    const std::vector<double> e = TrueMatchErrors(
        (*r)[i], b.source_disparity[static_cast<int64_t>(i)], b.samples[i].T_ts.se3(), cam);
    q.errors_px.insert(q.errors_px.end(), e.begin(), e.end());
    q.inliers += (*r)[i].inliers;
  }
  return q;
}

TEST(LearningTest, FeatNetTrainingSharpensTheMatchesTheServedLocalizerMakes) {
  const auto& tiny = GetTinyDataset(DayWorld());
  NoctuaConfig config = tiny.config;
  config.train.learning_rate = 1e-4;
  config.train.batch_size = 1;
  UtiasDataset dataset = *ReadUtiasDataset(tiny.root);
  Manifest manifest = *ReadManifest(tiny.manifest);
  LoaderOptions lo = config.data.loader;
  lo.shuffle = false;
  lo.workers = 0;
  auto loader = PairLoader::Create(dataset, manifest.train, lo, config.data.sgbm);
  ASSERT_TRUE(loader.ok()) << loader.status();
  const std::vector<size_t> pairs = {0};
  StatusOr<PairBatch> seen = (*loader)->Read(pairs);
  ASSERT_TRUE(seen.ok()) << seen.status();

  StatusOr<ModelBundle> bundle = CreateModelBundle(Method::kFeatNet, config, at::kCPU, true, 9);
  ASSERT_TRUE(bundle.ok()) << bundle.status();
  const Quality before = Measure(*bundle, *seen, config);
  StatusOr<std::unique_ptr<StageTrainer>> t = StageTrainer::Create(&*bundle, 0, config);
  ASSERT_TRUE(t.ok()) << t.status();
  const int kSteps = 10;
  for (int step = 0; step < kSteps; ++step) {
    StatusOr<PairBatch> b = (*loader)->Read({pairs[static_cast<size_t>(step) % pairs.size()]});
    ASSERT_TRUE(b.ok()) << b.status();
    (*t)->ZeroGrad();
    StatusOr<StepLosses> l = (*t)->ForwardBackward(*b, /*pose_enabled=*/true);
    ASSERT_TRUE(l.ok()) << l.status();
    ASSERT_TRUE(l->has_gradient) << "step " << step << ": no supervised match";
    (*t)->Step();
  }
  const Quality after = Measure(*bundle, *seen, config);
  std::printf("matches within 2 px: %.1f %% -> %.1f %%; median error %.1f -> %.1f px; RANSAC "
              "inliers %d -> %d\n",
              100 * before.WithinPx(2), 100 * after.WithinPx(2), before.Median(), after.Median(),
              before.inliers, after.inliers);
  // Measured here (2026-12-20, 2 cores): within 2 px 12.0 % -> 20.7 %, median 14.1 -> 6.5 px,
  // RANSAC inliers 29 -> 34. An untrained, wrongly differentiated or wrongly evaluated
  // network stays where it started.
  EXPECT_GT(after.WithinPx(2), 1.5 * before.WithinPx(2));
  EXPECT_LT(after.Median(), 0.8 * before.Median());

  // The same networks as the service loads them: a checkpoint file with its config, the
  // learned localizer computing its own disparity from the stereo images.
  const std::string dir = ::testing::TempDir() + "/learning_test";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  Checkpoint ck;
  ck.meta.method = "featnet";
  ck.meta.config_json = WriteJsonFields(config);
  SaveBundle(*bundle, &ck);
  ASSERT_TRUE(WriteCheckpoint(dir + "/featnet.ckpt", ck).ok());
  LocalizerSpec spec;
  spec.method = "featnet";
  spec.checkpoint = dir + "/featnet.ckpt";
  StatusOr<std::unique_ptr<Localizer>> served = CreateLocalizer(spec, config);
  ASSERT_TRUE(served.ok()) << served.status();
  PairInferenceInputs in;
  in.source_left = seen->source_left;
  in.target_left = seen->target_left;
  in.source_disparity = seen->source_disparity;
  in.target_disparity = seen->target_disparity;
  in.calibration = *BatchCalibration(seen->calibration);
  StatusOr<std::vector<PoseEstimate>> direct = InferPairs(*bundle, in, config, config.ransac);
  ASSERT_TRUE(direct.ok()) << direct.status();
  for (size_t i = 0; i < pairs.size(); ++i) {
    const Sample& s = seen->samples[i];
    auto src = (*served)->Prepare(StereoFrameAt(dataset, s.source), FrameRole::kSource);
    auto tgt = (*served)->Prepare(StereoFrameAt(dataset, s.target), FrameRole::kTarget);
    ASSERT_TRUE(src.ok() && tgt.ok()) << src.status() << tgt.status();
    StatusOr<LocalizationResult> r = (*served)->Match(**src, **tgt, config.ransac);
    ASSERT_TRUE(r.ok()) << r.status();
    const PoseEstimate& d = (*direct)[i];
    EXPECT_EQ(r->outcome, d.outcome) << "pair " << i;
    EXPECT_EQ(r->inliers, d.inliers) << "pair " << i;
    if (r->localized() && d.localized()) {
      EXPECT_LT(SE3::TranslationDistance(r->T_target_source.se3(), d.T_target_source.se3()), 1e-4);
    }
  }
}

// Pose loss alone (every other weight 0): the gradient reaches TransNet's first and last
// convolutions and FeatNet's encoder and both decoders of the joint model.
TEST(LearningTest, JointPoseGradientReachesBothNetworks) {
  const auto& tiny = GetTinyDataset(DayWorld());
  NoctuaConfig config = tiny.config;
  config.train.weights.style = config.train.weights.content = config.train.weights.keypoint = 0;
  config.train.outlier_tolerance = 20;  // an untrained joint model: enough inliers for a pose
  UtiasDataset dataset = *ReadUtiasDataset(tiny.root);
  Manifest manifest = *ReadManifest(tiny.manifest);
  LoaderOptions lo = config.data.loader;
  lo.shuffle = false;
  lo.workers = 0;
  auto loader = PairLoader::Create(dataset, manifest.train, lo, config.data.sgbm);
  ASSERT_TRUE(loader.ok()) << loader.status();
  StatusOr<PairBatch> b = (*loader)->Read({0});
  ASSERT_TRUE(b.ok()) << b.status();
  StatusOr<ModelBundle> bundle = CreateModelBundle(Method::kJoint, config, at::kCPU, true, 9);
  ASSERT_TRUE(bundle.ok()) << bundle.status();
  StatusOr<std::unique_ptr<StageTrainer>> t = StageTrainer::Create(&*bundle, 0, config);
  ASSERT_TRUE(t.ok()) << t.status();
  (*t)->ZeroGrad();
  StatusOr<StepLosses> l = (*t)->ForwardBackward(*b, /*pose_enabled=*/true);
  ASSERT_TRUE(l.ok()) << l.status();
  ASSERT_TRUE(l->terms.count("pose")) << "no pose-usable pair";
  EXPECT_GT(l->terms.at("pose"), 0);
  auto grad_norm = [](const torch::nn::Module& m, const std::string& prefix) {
    double sum = 0;
    int found = 0;
    for (const auto& p : m.named_parameters()) {
      if (p.key().rfind(prefix, 0) != 0) continue;
      ++found;
      if (p.value().grad().defined()) sum += p.value().grad().pow(2).sum().item<double>();
    }
    EXPECT_GT(found, 0) << prefix;
    return std::sqrt(sum);
  };
  const torch::nn::Module& transnet = *bundle->transnet;
  const torch::nn::Module& featnet = *bundle->featnet;
  std::vector<std::string> transnet_names;
  for (const auto& p : transnet.named_parameters()) transnet_names.push_back(p.key());
  ASSERT_FALSE(transnet_names.empty());
  EXPECT_GT(grad_norm(transnet, transnet_names.front()), 0) << transnet_names.front();
  EXPECT_GT(grad_norm(transnet, transnet_names.back()), 0) << transnet_names.back();
  EXPECT_GT(grad_norm(featnet, "encoder."), 0);
  EXPECT_GT(grad_norm(featnet, "detector."), 0);
  EXPECT_GT(grad_norm(featnet, "score."), 0);
}

}  // namespace
}  // namespace noctua
