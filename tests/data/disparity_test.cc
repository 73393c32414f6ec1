#include "core/data/disparity.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "core/data/image_codec.h"
#include "core/util/files.h"
#include "tests/data/test_dataset.h"

namespace noctua {
namespace {

using testing_data::MakeTempDir;
using testing_data::TestDatasetOptions;
using testing_data::WriteTestDataset;

class DisparityTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = MakeTempDir("disparity");
    TestDatasetOptions o;
    o.runs = 1;
    o.frames = 2;
    o.width = 128;
    o.height = 48;
    o.wall_disparity = 11;
    world_ = WriteTestDataset(root_, o);
    const UtiasLayout layout(root_);
    left_ = *ReadImageFile(layout.ImagePath({0, 0}, StereoSide::kLeft));
    right_ = *ReadImageFile(layout.ImagePath({0, 0}, StereoSide::kRight));
    depth_ = *ReadDepthFile(layout.DepthPath({0, 0}, StereoSide::kLeft), 128, 48);
  }
  std::string root_;
  testing_data::TestDataset world_;
  Image left_, right_;
  FloatImage depth_;
};

TEST_F(DisparityTest, SgbmRecoversAKnownShiftAndComparesAgainstDepth) {
  const SgbmOptions o;
  StatusOr<FloatImage> d = ComputeDisparity(left_, right_, o);
  ASSERT_TRUE(d.ok()) << d.status();
  // Independent truth: the right image is the left one shifted by 11 pixels.
  int good = 0, valid = 0;
  for (int y = 0; y < 48; ++y) {
    for (int x = o.num_disparities; x < 128; ++x) {
      if (d->at(x, y) <= 1e-3) continue;
      ++valid;
      good += std::fabs(d->at(x, y) - 11.0f) < 0.5f;
    }
  }
  EXPECT_GT(valid, 0.8 * 48 * (128 - 48));
  EXPECT_GT(good, 0.95 * valid);
  // Everything SGBM cannot see is clamped, never below min_value.
  for (size_t i = 0; i < d->size(); ++i) ASSERT_GE(d->data()[i], 1e-4f);
  EXPECT_FLOAT_EQ(d->at(0, 0), 1e-4f);  // the left border has no search range

  const StereoCalibration& c = world_.calibration.stereo;
  StatusOr<DisparityErrorStats> s = CompareDisparity(*d, depth_, c.fu, c.baseline, o);
  ASSERT_TRUE(s.ok());
  EXPECT_EQ(s->truth_pixels, 128 * 48);
  EXPECT_EQ(s->valid_pixels, valid);
  EXPECT_LT(s->median_abs(), 0.25);
  EXPECT_LT(s->fraction_over_1px(), 0.05);
  // A disparity map made from the truth itself has zero error.
  FloatImage exact(128, 48);
  for (size_t i = 0; i < exact.size(); ++i) {
    exact.data()[i] = static_cast<float>(c.fu * c.baseline / depth_.data()[i]);
  }
  StatusOr<DisparityErrorStats> zero = CompareDisparity(exact, depth_, c.fu, c.baseline, o);
  EXPECT_EQ(zero->valid_pixels, 128 * 48);
  EXPECT_LT(zero->mean_abs(), 1e-5);
}

TEST_F(DisparityTest, CacheHitReturnsIdenticalData) {
  const std::string dir = MakeTempDir("dcache");
  StatusOr<DisparityCache> cache = DisparityCache::Open(dir, SgbmOptions{});
  ASSERT_TRUE(cache.ok());
  bool hit = true;
  StatusOr<FloatImage> first = cache->Get(left_, right_, &hit);
  ASSERT_TRUE(first.ok()) << first.status();
  EXPECT_FALSE(hit);
  const std::string path = cache->PathForKey(cache->Key(left_, right_));
  EXPECT_TRUE(PathExists(path));
  StatusOr<FloatImage> second = cache->Get(left_, right_, &hit);
  ASSERT_TRUE(second.ok());
  EXPECT_TRUE(hit);
  EXPECT_EQ(*second, *first);
  EXPECT_EQ(*first, *ComputeDisparity(left_, right_, SgbmOptions{}));

  // Other parameters or other pixels: another key.
  SgbmOptions other;
  other.uniqueness_ratio = 10;
  StatusOr<DisparityCache> cache2 = DisparityCache::Open(dir, other);
  EXPECT_NE(cache2->Key(left_, right_), cache->Key(left_, right_));
  Image changed = left_;
  changed.at(3, 3, 1) ^= 1;
  EXPECT_NE(cache->Key(changed, right_), cache->Key(left_, right_));

  // A damaged entry is recomputed.
  ASSERT_TRUE(WriteFileAtomic(path, "Pf\n3 3\n-1\n").ok());
  StatusOr<FloatImage> third = cache->Get(left_, right_, &hit);
  ASSERT_TRUE(third.ok());
  EXPECT_FALSE(hit);
  EXPECT_EQ(*third, *first);
}

TEST_F(DisparityTest, SizeMismatchIsAnError) {
  EXPECT_EQ(ComputeDisparity(left_, Image(64, 48, 3), SgbmOptions{}).status().code(),
            StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace noctua
