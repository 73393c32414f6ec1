#include "core/features/classical_localizer.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <opencv2/core.hpp>

#include "core/features/classical_stereo.h"
#include "tests/surf/synthetic_scene.h"

namespace noctua {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;

// A rendered room seen from the source camera (the scene frame) and from a target camera
// 0.3 m forward, 0.1 m right and yawed 3 degrees: the true T_target_source and disparities are
// known exactly.
class RenderedPairTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    StatusOr<StereoCamera> camera = StereoCamera::Create(testing::TestCalibration());
    ASSERT_TRUE(camera.ok());
    camera_ = new StereoCamera(*camera);
    const Eigen::Matrix3d R_st = RotationFromRollPitchYaw(0.0, 3.0 * kDeg, 0.0);
    const Eigen::Vector3d centre(0.1, 0.0, 0.3);  // target camera centre in the source frame
    truth_ = new SE3(R_st.transpose(), -(R_st.transpose() * centre));
    const std::vector<testing::TexturedRect> scene = testing::RoomScene();
    source_ = new testing::RenderedStereo(testing::RenderStereo(scene, *camera_, 128, 96, SE3()));
    target_ = new testing::RenderedStereo(testing::RenderStereo(scene, *camera_, 128, 96, *truth_));
  }
  static void TearDownTestSuite() {
    delete camera_;
    delete truth_;
    delete source_;
    delete target_;
  }

  static ClassicalOptions Options() {
    ClassicalOptions o;
    o.sgbm.num_disparities = 32;  // the rig's disparities are below 20 pixels
    return o;
  }

  // The public 4 m inlier threshold is meant for outdoor scenes up to 400 m deep; this room is
  // 8 m deep, so the threshold shrinks with it.
  static RansacOptions Ransac() {
    RansacOptions o;
    o.inlier_threshold = 0.25;
    return o;
  }

  static ClassicalLocalization Localize(ClassicalMethod method, bool true_disparity,
                                        const ClassicalOptions& options = Options()) {
    ClassicalStereoFrame s{source_->left, source_->right,
                           true_disparity ? source_->disparity : cv::Mat()};
    ClassicalStereoFrame t{target_->left, target_->right,
                           true_disparity ? target_->disparity : cv::Mat()};
    const auto t0 = std::chrono::steady_clock::now();
    StatusOr<ClassicalLocalization> r =
        LocalizeClassical(s, t, *camera_, method, options, Ransac());
    const double wall = std::chrono::duration<double, std::milli>(
        std::chrono::steady_clock::now() - t0).count();
    EXPECT_TRUE(r.ok()) << r.status();
    if (r.ok()) {  // Its stages' times fit in the call's.
      EXPECT_GT(r->features_ms, 0.0);
      EXPECT_GE(r->matching_ms, 0.0);
      EXPECT_GT(r->ransac_ms, 0.0);
      EXPECT_LE(r->features_ms + r->matching_ms + r->ransac_ms, wall + 1e-6);
    }
    return r.ok() ? *r : ClassicalLocalization();
  }

  static void ExpectNearTruth(const ClassicalLocalization& r, double metres, double degrees,
                              int min_inliers) {
    ASSERT_TRUE(r.localized()) << RansacOutcomeName(r.outcome);
    const SE3& T = r.T_target_source.se3();
    EXPECT_LT(SE3::TranslationDistance(T, *truth_), metres);
    EXPECT_LT(SE3::RotationAngle(T, *truth_), degrees * kDeg);
    EXPECT_GE(r.inliers, min_inliers);
    // Bookkeeping is consistent.
    EXPECT_LE(r.source_with_depth, r.source_keypoints);
    EXPECT_LE(r.candidates, r.source_with_depth);  // one match per source keypoint at most
    ASSERT_EQ(r.source_points.size(), static_cast<size_t>(r.candidates));
    ASSERT_EQ(r.inlier_mask.size(), static_cast<size_t>(r.candidates));
    int inliers = 0;
    for (uint8_t m : r.inlier_mask) inliers += m;
    EXPECT_EQ(inliers, r.inliers);
    // Inlier matches obey the true motion: project the source point's true 3D position.
    const cv::Mat& ds = source_->disparity;
    for (size_t k = 0; k < r.inlier_mask.size(); ++k) {
      if (!r.inlier_mask[k]) continue;
      const Eigen::Vector2d& ps = r.source_points[k];
      const double d = ds.at<float>(static_cast<int>(std::lround(ps.y())),
                                    static_cast<int>(std::lround(ps.x())));
      const Eigen::Vector3d uvd =
          camera_->Project(*truth_ * camera_->BackProject(ps.x(), ps.y(), d));
      EXPECT_LT((uvd.head<2>() - r.target_points[k]).norm(), 3.0) << "match " << k;
    }
  }

  static StereoCamera* camera_;
  static SE3* truth_;
  static testing::RenderedStereo* source_;
  static testing::RenderedStereo* target_;
};

StereoCamera* RenderedPairTest::camera_ = nullptr;
SE3* RenderedPairTest::truth_ = nullptr;
testing::RenderedStereo* RenderedPairTest::source_ = nullptr;
testing::RenderedStereo* RenderedPairTest::target_ = nullptr;

TEST_F(RenderedPairTest, SgbmDisparityAgreesWithTheTruth) {
  StatusOr<cv::Mat> d = ComputeClassicalDisparity(source_->left, source_->right, Options().sgbm);
  ASSERT_TRUE(d.ok()) << d.status();
  ASSERT_EQ(d->type(), CV_32FC1);
  int valid = 0, close = 0;
  for (int y = 0; y < d->rows; ++y) {
    for (int x = 0; x < d->cols; ++x) {
      const float v = d->at<float>(y, x);
      EXPECT_GE(v, 1e-4f);  // invalid values are clamped to min_value
      if (v < 1.0f) continue;
      ++valid;
      close += std::abs(v - source_->disparity.at<float>(y, x)) < 0.5f;
    }
  }
  // SGBM has no disparity in the 32 leftmost columns (a quarter of 128) and loses a few more.
  EXPECT_GT(valid, d->rows * d->cols * 6 / 10);
  EXPECT_GT(close, valid * 9 / 10);
}

TEST_F(RenderedPairTest, SurfWithTrueDisparityIsCloseToTheTruth) {
  ExpectNearTruth(Localize(ClassicalMethod::kSurf, true), 0.06, 0.7, 20);
}

TEST_F(RenderedPairTest, SurfWithSgbmIsCloseToTheTruth) {
  ExpectNearTruth(Localize(ClassicalMethod::kSurf, false), 0.12, 1.2, 15);
}

TEST_F(RenderedPairTest, UprightSurfAlsoLocalizes) {
  ClassicalOptions options = Options();
  options.surf.upright = true;
  ExpectNearTruth(Localize(ClassicalMethod::kSurf, false, options), 0.12, 1.2, 15);
}

TEST_F(RenderedPairTest, SiftLocalizes) {
  ExpectNearTruth(Localize(ClassicalMethod::kSift, true), 0.04, 0.4, 40);
  ExpectNearTruth(Localize(ClassicalMethod::kSift, false), 0.08, 0.8, 30);
}

TEST_F(RenderedPairTest, OrbLocalizes) {
  ExpectNearTruth(Localize(ClassicalMethod::kOrb, true), 0.04, 0.8, 20);
  ExpectNearTruth(Localize(ClassicalMethod::kOrb, false), 0.15, 0.8, 15);
}

TEST_F(RenderedPairTest, IdenticalPairsGiveTheIdentity) {
  for (ClassicalMethod m :
       {ClassicalMethod::kSurf, ClassicalMethod::kSift, ClassicalMethod::kOrb}) {
    ClassicalStereoFrame s{source_->left, source_->right, cv::Mat()};
    StatusOr<ClassicalLocalization> r = LocalizeClassical(s, s, *camera_, m, Options(), Ransac());
    ASSERT_TRUE(r.ok()) << r.status();
    ASSERT_TRUE(r->localized()) << ClassicalMethodName(m);
    EXPECT_LT(r->T_target_source.se3().translation().norm(), 1e-9) << ClassicalMethodName(m);
    EXPECT_EQ(r->inliers, r->candidates);
  }
}

TEST_F(RenderedPairTest, TexturelessImagesAreNotLocalized) {
  const cv::Mat flat(96, 128, CV_8UC1, cv::Scalar(120));
  ClassicalStereoFrame f{flat, flat, cv::Mat()};
  ClassicalStereoFrame s{source_->left, source_->right, cv::Mat()};
  for (ClassicalMethod m :
       {ClassicalMethod::kSurf, ClassicalMethod::kSift, ClassicalMethod::kOrb}) {
    StatusOr<ClassicalLocalization> r = LocalizeClassical(s, f, *camera_, m, Options(), Ransac());
    ASSERT_TRUE(r.ok()) << r.status();
    EXPECT_FALSE(r->localized());
    EXPECT_EQ(r->outcome, RansacOutcome::kTooFewPoints);
    EXPECT_EQ(r->target_keypoints, 0);
    EXPECT_TRUE(r->T_target_source.se3().translation().isZero());
  }
}

TEST_F(RenderedPairTest, AcceptsRgbAndFloatImages) {
  cv::Mat rgb_left, rgb_right, float_left, float_right;
  cv::Mat channels[3] = {target_->left, target_->left, target_->left};
  cv::merge(channels, 3, rgb_left);
  cv::Mat channels_r[3] = {target_->right, target_->right, target_->right};
  cv::merge(channels_r, 3, rgb_right);
  target_->left.convertTo(float_left, CV_32F, 1.0 / 255);
  target_->right.convertTo(float_right, CV_32F, 1.0 / 255);
  ClassicalStereoFrame s{source_->left, source_->right, cv::Mat()};
  for (const ClassicalStereoFrame& t : {ClassicalStereoFrame{rgb_left, rgb_right, cv::Mat()},
                                        ClassicalStereoFrame{float_left, float_right, cv::Mat()}}) {
    StatusOr<ClassicalLocalization> r =
        LocalizeClassical(s, t, *camera_, ClassicalMethod::kSurf, Options(), Ransac());
    ASSERT_TRUE(r.ok()) << r.status();
    ExpectNearTruth(*r, 0.12, 1.2, 15);
  }
}

TEST_F(RenderedPairTest, RejectsMalformedInput) {
  ClassicalStereoFrame good{source_->left, source_->right, cv::Mat()};
  const auto code = [&](const ClassicalStereoFrame& s, const ClassicalOptions& o) {
    return LocalizeClassical(s, good, *camera_, ClassicalMethod::kSurf, o, Ransac())
        .status()
        .code();
  };
  EXPECT_EQ(code({cv::Mat(), source_->right, cv::Mat()}, Options()), StatusCode::kInvalidArgument);
  EXPECT_EQ(code({source_->left, source_->right(cv::Rect(0, 0, 64, 48)), cv::Mat()}, Options()),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(code({source_->left, source_->right, cv::Mat(96, 128, CV_8UC1)}, Options()),
            StatusCode::kInvalidArgument);
  ClassicalOptions bad = Options();
  bad.sgbm.num_disparities = 20;
  EXPECT_EQ(code(good, bad), StatusCode::kInvalidArgument);
  bad = Options();
  bad.ratio = 1.5;
  EXPECT_EQ(code(good, bad), StatusCode::kInvalidArgument);
}

TEST(ClassicalMethodTest, NamesRoundTrip) {
  for (ClassicalMethod m :
       {ClassicalMethod::kSurf, ClassicalMethod::kSift, ClassicalMethod::kOrb}) {
    StatusOr<ClassicalMethod> parsed = ParseClassicalMethod(ClassicalMethodName(m));
    ASSERT_TRUE(parsed.ok());
    EXPECT_EQ(*parsed, m);
  }
  EXPECT_EQ(ParseClassicalMethod("featnet").status().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace noctua
