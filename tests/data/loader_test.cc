#include "core/data/loader.h"

#include <gtest/gtest.h>

#include <chrono>
#include <filesystem>
#include <set>
#include <thread>

#include "core/data/disparity.h"
#include "core/data/image_codec.h"
#include "core/data/pose_graph.h"
#include "tests/data/test_dataset.h"

namespace noctua {
namespace {

using testing_data::MakeTempDir;
using testing_data::TestDatasetOptions;
using testing_data::WriteTestDataset;

class LoaderTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = MakeTempDir("loader");
    TestDatasetOptions o;
    o.runs = 3;
    o.frames = 8;
    o.width = 64;
    o.height = 48;
    o.depth = false;
    WriteTestDataset(root_, o);
    dataset_ = *ReadUtiasDataset(root_);
    const PoseGraph graph = *PoseGraph::FromDataset(dataset_);
    PairOptions p;
    p.query_runs = {1, 2};
    p.test_runs = {2};
    p.train_pairs = 11;
    p.test_pairs = 3;
    samples_ = SamplePairs(dataset_, graph, p)->train;
  }
  std::vector<int64_t> EpochIds(PairLoader* loader, int64_t epoch) {
    loader->StartEpoch(epoch);
    std::vector<int64_t> ids;
    while (true) {
      StatusOr<std::optional<PairBatch>> b = loader->Next();
      EXPECT_TRUE(b.ok()) << b.status();
      if (!b.ok() || !b->has_value()) break;
      for (int64_t i = 0; i < (*b)->sample_ids.size(0); ++i) {
        ids.push_back((*b)->sample_ids.data_ptr<int64_t>()[i]);
      }
    }
    return ids;
  }
  std::string root_;
  UtiasDataset dataset_;
  std::vector<Sample> samples_;
};

TEST_F(LoaderTest, BatchesHoldTheSamplesImagesDisparitiesAndLabels) {
  LoaderOptions o;
  o.batch_size = 4;
  o.workers = 2;
  o.shuffle = false;
  o.load_right = true;
  auto loader = PairLoader::Create(dataset_, samples_, o, SgbmOptions{});
  ASSERT_TRUE(loader.ok()) << loader.status();
  EXPECT_EQ((*loader)->batches_per_epoch(), 3);  // 11 samples: 4 + 4 + 3
  StatusOr<std::optional<PairBatch>> b = (*loader)->Next();
  ASSERT_TRUE(b.ok()) << b.status();
  ASSERT_TRUE(b->has_value());
  const PairBatch& batch = **b;
  EXPECT_EQ(batch.source_left.sizes(), (at::IntArrayRef{4, 3, 48, 64}));
  EXPECT_EQ(batch.target_right.sizes(), (at::IntArrayRef{4, 3, 48, 64}));
  EXPECT_EQ(batch.source_disparity.sizes(), (at::IntArrayRef{4, 48, 64}));
  EXPECT_EQ(batch.T_ts.sizes(), (at::IntArrayRef{4, 4, 4}));
  const UtiasLayout layout(root_);
  for (int64_t i = 0; i < 4; ++i) {
    const Sample& s = samples_[i];
    EXPECT_EQ(batch.sample_ids.data_ptr<int64_t>()[i], s.id);
    const Image tl = *ReadImageFile(layout.ImagePath(s.target, StereoSide::kLeft));
    const Image sr = *ReadImageFile(layout.ImagePath(s.source, StereoSide::kRight));
    const float* t = batch.target_left.data_ptr<float>() + i * 3 * 48 * 64;
    const float* r = batch.source_right.data_ptr<float>() + i * 3 * 48 * 64;
    for (auto [x, y, c] : {std::tuple{0, 0, 0}, {63, 47, 2}, {17, 30, 1}}) {
      EXPECT_FLOAT_EQ(t[c * 48 * 64 + y * 64 + x], tl.at(x, y, c) / 255.0f);
      EXPECT_FLOAT_EQ(r[c * 48 * 64 + y * 64 + x], sr.at(x, y, c) / 255.0f);
    }
    const Image sl = *ReadImageFile(layout.ImagePath(s.source, StereoSide::kLeft));
    const FloatImage d = *ComputeDisparity(sl, sr, SgbmOptions{});
    EXPECT_EQ(std::memcmp(d.data(), batch.source_disparity.data_ptr<float>() + i * 48 * 64,
                          48 * 64 * sizeof(float)),
              0);
    const auto T = s.T_ts.se3().RowMajor();
    for (int k = 0; k < 16; ++k) EXPECT_EQ(batch.T_ts.data_ptr<double>()[i * 16 + k], T[k]);
    EXPECT_EQ(batch.calibration.data_ptr<double>()[i * 5], dataset_.calibration.stereo.fu);
  }
}

TEST_F(LoaderTest, EveryEpochYieldsEachSampleOnceInASeededOrder) {
  LoaderOptions o;
  o.batch_size = 3;
  o.seed = 9;
  o.workers = 1;
  auto one = *PairLoader::Create(dataset_, samples_, o, SgbmOptions{});
  o.workers = 3;
  o.prefetch_batches = 2;
  auto three = *PairLoader::Create(dataset_, samples_, o, SgbmOptions{});
  const std::vector<int64_t> a0 = EpochIds(one.get(), 0), b0 = EpochIds(three.get(), 0);
  EXPECT_EQ(a0, b0) << "the order does not depend on the number of workers";
  EXPECT_EQ(std::set<int64_t>(a0.begin(), a0.end()).size(), samples_.size());
  EXPECT_EQ(a0.size(), samples_.size());
  const std::vector<int64_t> a1 = EpochIds(one.get(), 1);
  EXPECT_NE(a0, a1) << "another epoch, another order";
  EXPECT_EQ(EpochIds(one.get(), 0), a0) << "an epoch repeats exactly";
  // Restarting mid-epoch drops what was prepared.
  one->StartEpoch(1);
  ASSERT_TRUE(one->Next().ok());
  EXPECT_EQ(EpochIds(one.get(), 1), a1);
  // drop_last drops the final partial batch.
  o.drop_last = true;
  auto dropped = *PairLoader::Create(dataset_, samples_, o, SgbmOptions{});
  EXPECT_EQ(EpochIds(dropped.get(), 0).size(), 9u);
}

TEST_F(LoaderTest, PrefetchIsBoundedAndTheCacheServesTheSecondEpoch) {
  LoaderOptions o;
  o.batch_size = 1;
  o.workers = 3;
  o.prefetch_batches = 2;
  o.shuffle = false;
  o.disparity_cache = MakeTempDir("loader_cache");
  auto loader = *PairLoader::Create(dataset_, samples_, o, SgbmOptions{});
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  // Nothing consumed: at most 2 batches of 1 pair (2 disparities each) prepared.
  EXPECT_LE(loader->cache_misses() + loader->cache_hits(), 4);
  EXPECT_GE(loader->cache_misses() + loader->cache_hits(), 2);
  EpochIds(loader.get(), 0);
  const int64_t misses = loader->cache_misses();
  EXPECT_GT(misses, 0);
  EpochIds(loader.get(), 1);
  EXPECT_EQ(loader->cache_misses(), misses) << "the second epoch comes from the cache";
  EXPECT_GE(loader->cache_hits(), 2 * static_cast<int64_t>(samples_.size()));
}

TEST_F(LoaderTest, AMissingImageComesBackNamingTheSample) {
  std::filesystem::remove(UtiasLayout(root_).ImagePath(samples_[1].target, StereoSide::kLeft));
  LoaderOptions o;
  o.batch_size = 1;
  o.shuffle = false;
  auto loader = *PairLoader::Create(dataset_, samples_, o, SgbmOptions{});
  ASSERT_TRUE(loader->Next().ok());
  StatusOr<std::optional<PairBatch>> b = loader->Next();
  ASSERT_FALSE(b.ok());
  EXPECT_EQ(b.status().code(), StatusCode::kNotFound);
  EXPECT_NE(b.status().message().find(fmt::format("sample {} ", samples_[1].id)), std::string::npos)
      << b.status();
  EXPECT_NE(b.status().message().find("images/left"), std::string::npos) << b.status();
  EXPECT_TRUE(loader->Next().ok()) << "later batches still come";
}

TEST(EpochOrderTest, IsAPermutation) {
  const std::vector<size_t> order = EpochOrder(100, true, 3, 7);
  std::set<size_t> s(order.begin(), order.end());
  EXPECT_EQ(s.size(), 100u);
  EXPECT_EQ(*s.rbegin(), 99u);
  EXPECT_EQ(EpochOrder(5, false, 3, 7), (std::vector<size_t>{0, 1, 2, 3, 4}));
}

}  // namespace
}  // namespace noctua
