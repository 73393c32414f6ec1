#include "core/train/pair_training_model.h"

#include <cstdio>
#include <string>
#include <vector>

#include <ATen/ATen.h>
#include <ATen/Context.h>
#include <ATen/Parallel.h>
#include <gtest/gtest.h>

#include "core/train/training_loop.h"
#include "tests/support/tiny_dataset.h"

namespace noctua {
namespace {

// A FeatNet training model on the tiny dataset, seed 5, with the pose losses on from the first
// step and RANSAC-free supervision from 3 inliers (a 64 x 48 image has few keypoints);
// `read_ahead` is data.loader.read_ahead.
StatusOr<std::unique_ptr<PairTrainingModel>> TinyFeatNetModel(const char* read_ahead = "auto") {
  const testing::TinyDataset& data = testing::GetTinyDataset();
  NoctuaConfig config = data.config;
  config.train.keypoint_only_epochs = 0;
  config.train.min_inliers = 3;
  config.data.loader.read_ahead = read_ahead;
  PairTrainingModelOptions o;
  o.data_dir = data.root;
  o.manifest = data.manifest;
  o.seed = 5;
  return CreatePairTrainingModel(Method::kFeatNet, config, o);
}

TEST(PairTrainingModelOptionsTest, ReadsEveryKeyAndKeepsWhatTheTextLeavesOut) {
  PairTrainingModelOptions o;
  o.data_dir = "/data/world";
  o.manifest = "/data/world/other.txt";
  ASSERT_TRUE(ParsePairTrainingModelOptions(
                  R"({"pretrained_featnet": "/ck/featnet.ckpt", "stage": 1,
                      "init_checkpoint": "/ck/stage0.ckpt"})",
                  &o)
                  .ok());
  EXPECT_EQ(o.pretrained_featnet, "/ck/featnet.ckpt");
  EXPECT_EQ(o.init_checkpoint, "/ck/stage0.ckpt");
  EXPECT_EQ(o.stage, 1);
  EXPECT_EQ(o.manifest, "/data/world/other.txt");  // absent: unchanged
  EXPECT_EQ(o.data_dir, "/data/world");            // not a model option
  EXPECT_TRUE(ParsePairTrainingModelOptions("", &o).ok());
  EXPECT_EQ(o.stage, 1);
}

TEST(PairTrainingModelOptionsTest, BadTextNamesTheFieldAndChangesNothing) {
  PairTrainingModelOptions o;
  o.stage = 1;
  o.manifest = "m.txt";
  for (const char* text : {R"({"stage": "one"})", R"({"stgae": 1})", R"({"manifest": 3})",
                           R"([1, 2])", "{not json", R"({"stage": 1.5})"}) {
    SCOPED_TRACE(text);
    const Status s = ParsePairTrainingModelOptions(text, &o);
    ASSERT_FALSE(s.ok());
    EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
    EXPECT_NE(s.message().find("model_options"), std::string::npos) << s;
    EXPECT_EQ(o.stage, 1);
    EXPECT_EQ(o.manifest, "m.txt");
  }
  const Status unknown = ParsePairTrainingModelOptions(R"({"stgae": 1})", &o);
  EXPECT_NE(unknown.message().find("stgae"), std::string::npos) << unknown;
  const Status type = ParsePairTrainingModelOptions(R"({"stage": "one"})", &o);
  EXPECT_NE(type.message().find("stage"), std::string::npos) << type;
}

// The DataParallelModel contract: the gradient of a step is that of the mean loss over its
// global batch, whatever the micro-batch split (a worker's micro-batches and ranks sum their
// loss_scale-weighted gradients). Checked against the whole batch in one call.
TEST(PairTrainingModelTest, TheGradientOfAStepDoesNotDependOnItsMicroBatchSplit) {
  at::set_num_threads(1);
  // oneDNN picks other convolution kernels for a batch of one: with it, one pair at a time
  // differs from the whole batch by 6.5e-4 of the gradient's norm (halves: 5e-7). Without it
  // both are within 4e-6: the split itself changes nothing but the order of float sums.
  const bool mkldnn = at::globalContext().userEnabledMkldnn();
  at::globalContext().setUserEnabledMkldnn(false);
  StatusOr<std::unique_ptr<PairTrainingModel>> made = TinyFeatNetModel();
  ASSERT_TRUE(made.ok()) << made.status();
  PairTrainingModel& model = **made;
  ASSERT_TRUE(model.BeginEpoch(0).ok());
  const std::vector<int64_t> ids = {0, 1, 2, 3, 4, 5, 6, 7};
  auto gradient = [&](const std::vector<std::vector<int64_t>>& parts, double* usable) {
    model.ZeroGrad();
    *usable = 0;
    for (const std::vector<int64_t>& part : parts) {
      const double w = static_cast<double>(part.size()) / static_cast<double>(ids.size());
      StatusOr<std::map<std::string, double>> l = model.ForwardBackward(part, w);
      EXPECT_TRUE(l.ok()) << l.status();
      if (l.ok()) *usable += w * l->at("usable");
    }
    std::vector<at::Tensor> g;
    for (const at::Tensor& p : model.parameters()) {
      g.push_back(p.grad().defined() ? p.grad().detach().clone().flatten()
                                     : at::zeros({p.numel()}, p.options()));
    }
    return at::cat(g).to(at::kDouble);
  };
  double usable_whole = 0, usable_halves = 0, usable_singles = 0;
  const at::Tensor whole = gradient({ids}, &usable_whole);
  const at::Tensor halves = gradient({{0, 1, 2, 3}, {4, 5, 6, 7}}, &usable_halves);
  std::vector<std::vector<int64_t>> singles;
  for (int64_t id : ids) singles.push_back({id});
  const at::Tensor one_by_one = gradient(singles, &usable_singles);
  const double norm = whole.norm().item<double>();
  const double d_halves = (halves - whole).norm().item<double>() / norm;
  const double d_singles = (one_by_one - whole).norm().item<double>() / norm;
  std::printf("usable share %.3f; |halves - whole| / |whole| = %.3g, singles %.3g\n",
              usable_whole, d_halves, d_singles);
  EXPECT_GT(norm, 0.0);
  EXPECT_DOUBLE_EQ(usable_halves, usable_whole);
  EXPECT_LT(usable_whole, 1.0) << "every pair usable: the split would not be tested";
  EXPECT_LT(d_halves, 1e-5);
  EXPECT_LT(d_singles, 1e-5);
  at::globalContext().setUserEnabledMkldnn(mkldnn);
}

class NoCheckpoints final : public CheckpointSink {
 public:
  StatusOr<bool> Save(DataParallelModel&, const CheckpointPoint&, bool) override { return false; }
};

TEST(PairTrainingModelTest, ReadingAheadChangesWhenPairsAreReadNotWhatTheStepsCompute) {
  at::set_num_threads(1);
  std::vector<std::vector<at::Tensor>> trained;
  for (const char* read_ahead : {"on", "off"}) {
    StatusOr<std::unique_ptr<PairTrainingModel>> made = TinyFeatNetModel(read_ahead);
    ASSERT_TRUE(made.ok()) << made.status();
    // Batches of 4 in micro-batches of 2: hints within a step and across steps.
    const TrainSchedule schedule{(*made)->num_samples(), 4, 1};
    ScheduleStepPlan plan(schedule, /*seed=*/7, /*world_size=*/1, /*rank=*/0,
                          /*micro_batch_size=*/2);
    Collective none;
    NoCheckpoints sink;
    TrainingLoopOptions lo;
    lo.steps_per_epoch = schedule.steps_per_epoch();
    lo.stop_after = 3;
    const TrainingLoopResult r = RunTrainingLoop(**made, plan, none, sink, lo);
    ASSERT_EQ(r.end, TrainingLoopResult::End::kFinished) << r.status;
    std::vector<at::Tensor> params;
    for (const at::Tensor& p : (*made)->parameters()) params.push_back(p.detach().clone());
    trained.push_back(std::move(params));
  }
  ASSERT_EQ(trained[0].size(), trained[1].size());
  for (size_t i = 0; i < trained[0].size(); ++i) {
    EXPECT_TRUE(at::equal(trained[0][i], trained[1][i])) << "parameter " << i;
  }
}

}  // namespace
}  // namespace noctua
