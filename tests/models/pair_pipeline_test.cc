#include "core/models/pair_pipeline.h"

#include <ATen/ATen.h>
#include <gtest/gtest.h>

#include "core/geometry/frames.h"
#include "core/models/feature_ops.h"
#include "tests/models/test_util.h"

namespace noctua {
namespace {

constexpr int64_t kH = 48, kW = 64, kC = 64, kShift = 3;

StereoCamera Camera() {
  StereoCalibration c;
  c.fu = c.fv = 100;
  c.cu = 31.5;
  c.cv = 23.5;
  c.baseline = 0.24;
  return *StereoCamera::Create(c);
}

// A fronto-parallel wall 10 m away (disparity 2.4 px) seen by a target camera 0.3 m to the
// right of the source camera: a source pixel (u, v) appears at (u - 3, v) in the target.
struct Scene {
  FeatNetOutput source, target;
  at::Tensor disparity;
  SE3 T_ts;
};

Scene MakeScene() {
  Scene s;
  s.T_ts = SE3(Eigen::Matrix3d::Identity(), Eigen::Vector3d(-0.3, 0, 0));
  at::Tensor dt = testing::Randn({1, kC, kH, kW}, 1);
  at::Tensor ds = testing::Randn({1, kC, kH, kW}, 2);
  ds.narrow(3, kShift, kW - kShift).copy_(dt.narrow(3, 0, kW - kShift));
  std::vector<float> kp;
  for (int cy = 0; cy < 3; ++cy)
    for (int cx = 0; cx < 4; ++cx) {
      kp.push_back(8 + 16 * cx);
      kp.push_back(8 + 16 * cy);
    }
  s.source.keypoints = at::tensor(kp).view({1, 12, 2});
  s.source.descriptors = ds;
  s.source.keypoint_descriptors = NormaliseDescriptors(SampleBilinear(ds, s.source.keypoints), -1);
  s.source.keypoint_scores = at::full({1, 12}, 0.8f);
  s.source.scores = at::full({1, 1, kH, kW}, 0.8f);
  s.target.descriptors = dt;
  s.target.scores = at::full({1, 1, kH, kW}, 0.5f);
  s.disparity = at::full({1, kH, kW}, 2.4f);
  return s;
}

TEST(PairPipelineTest, RecoversAKnownShiftAndPoseExactly) {
  Scene s = MakeScene();
  const StereoCamera cam = Camera();
  MatcherOptions mo;
  mo.chunk_pixels = 1000;
  StatusOr<PairMatches> m = MatchPair(s.source, s.target, s.disparity, s.disparity, cam, mo);
  ASSERT_TRUE(m.ok()) << m.status();
  at::Tensor expect = s.source.keypoints - at::tensor({static_cast<float>(kShift), 0.0f});
  EXPECT_LE(testing::MaxAbsDiff(m->matches.target_points, expect), 1e-3);
  EXPECT_TRUE(m->valid.all().item<bool>());
  EXPECT_NEAR(m->matches.zncc.min().item<double>(), 1.0, 1e-4);
  EXPECT_NEAR(m->weights.max().item<double>(), 0.8 * 0.5, 1e-4);  // 0.5 (1 + 1) s_s s_t
  EXPECT_NEAR(m->source.points[0][0][2].item<double>(), 10.0, 1e-5);

  const at::Tensor T = Se3ToTensor(s.T_ts, at::TensorOptions().dtype(at::kFloat)).unsqueeze(0);
  FeatureLossOptions fo;
  fo.inliers.check = OutlierCheck::kPlanar;
  fo.keypoint = KeypointLoss::k3d;
  StatusOr<FeatureLosses> l = ComputeFeatureLosses(*m, T, CameraMounting::InTheDark().T_sv(),
                                                   cam.calibration(), fo);
  ASSERT_TRUE(l.ok()) << l.status();
  EXPECT_EQ(l->num_usable, 1);
  EXPECT_EQ(l->inliers.num_inliers[0].item<int64_t>(), 12);
  EXPECT_LT(l->keypoint.item<double>(), 1e-6);
  EXPECT_LT(l->pose.item<double>(), 1e-6);
  const SE3 est = TensorToSe3(PoseMatrices(l->estimate)[0]);
  EXPECT_LT(SE3::TranslationDistance(est, s.T_ts), 1e-3);
  EXPECT_LT(SE3::RotationAngle(est, s.T_ts), 1e-4);

  // Against a wrong label (0.5 m instead of 0.3 m) both losses are the hand values.
  const SE3 wrong(Eigen::Matrix3d::Identity(), Eigen::Vector3d(-0.5, 0, 0));
  const at::Tensor Tw = Se3ToTensor(wrong, at::TensorOptions().dtype(at::kFloat)).unsqueeze(0);
  StatusOr<FeatureLosses> lw = ComputeFeatureLosses(*m, Tw, CameraMounting::InTheDark().T_sv(),
                                                    cam.calibration(), fo);
  ASSERT_TRUE(lw.ok());
  EXPECT_NEAR(lw->keypoint.item<double>(), 0.04 / 3, 1e-4);
  EXPECT_NEAR(lw->pose.item<double>(), 0.04 / 3, 1e-4);

  // In pixels: 0.2 m of x error at 10 m is fu 0.2 / 10 = 2 px in u (none in v or d), so the
  // keypoint loss is 2^2 / 2 coordinates, and the stereo check passes every match at 3 px
  // and none at 1.5 px.
  fo.keypoint = KeypointLoss::kReprojection;
  fo.inliers.check = OutlierCheck::kStereo;
  fo.inliers.tolerance = 3.0;
  lw = ComputeFeatureLosses(*m, Tw, CameraMounting::InTheDark().T_sv(), cam.calibration(), fo);
  ASSERT_TRUE(lw.ok()) << lw.status();
  EXPECT_EQ(lw->inliers.num_inliers[0].item<int64_t>(), 12);
  EXPECT_NEAR(lw->inliers.error.max().item<double>(), 2.0, 1e-3);
  EXPECT_NEAR(lw->keypoint.item<double>(), 2.0, 1e-3);
  fo.inliers.tolerance = 1.5;
  lw = ComputeFeatureLosses(*m, Tw, CameraMounting::InTheDark().T_sv(), cam.calibration(), fo);
  ASSERT_TRUE(lw.ok());
  EXPECT_EQ(lw->inliers.num_inliers[0].item<int64_t>(), 0);
  EXPECT_FALSE(lw->inliers.usable[0].item<bool>());  // no pose from this pair
  // The keypoint loss still supervises every visible match (Huber beyond 1.5 px:
  // 2 * 1.5 * 2 - 1.5^2 = 3.75 per match, over 2 coordinates).
  EXPECT_EQ(lw->num_usable, 1);
  EXPECT_EQ(lw->supervised.sum().item<int64_t>(), 12);
  EXPECT_NEAR(lw->keypoint.item<double>(), 3.75 / 2, 1e-3);
  fo.supervision = KeypointSupervision::kInliers;  // the paper's: nothing left to learn from
  lw = ComputeFeatureLosses(*m, Tw, CameraMounting::InTheDark().T_sv(), cam.calibration(), fo);
  ASSERT_TRUE(lw.ok());
  EXPECT_EQ(lw->num_usable, 0);

  RansacOptions ro;
  StatusOr<std::vector<RansacResult>> r = RansacPoses(*m, cam.calibration(), ro);
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_EQ(r->size(), 1u);
  ASSERT_TRUE((*r)[0].ok()) << RansacOutcomeName((*r)[0].outcome);
  EXPECT_EQ((*r)[0].num_inliers, 12);
  EXPECT_LT(SE3::TranslationDistance((*r)[0].T, s.T_ts), 1e-3);
}

TEST(PairPipelineTest, InvalidDisparityGetsZeroWeightAndKeypointOnlyModeSkipsThePose) {
  Scene s = MakeScene();
  at::Tensor disp = s.disparity.clone();
  disp[0][8][8] = 0.0;  // source keypoint 0 has no depth
  StatusOr<PairMatches> m =
      MatchPair(s.source, s.target, disp, s.disparity, Camera(), MatcherOptions());
  ASSERT_TRUE(m.ok());
  EXPECT_FALSE(m->valid[0][0].item<bool>());
  EXPECT_EQ(m->weights[0][0].item<double>(), 0.0);
  EXPECT_GT(m->weights[0][1].item<double>(), 0.0);
  FeatureLossOptions fo;
  fo.pose = false;
  const at::Tensor T = Se3ToTensor(s.T_ts, at::TensorOptions().dtype(at::kFloat)).unsqueeze(0);
  StatusOr<FeatureLosses> l =
      ComputeFeatureLosses(*m, T, CameraMounting::InTheDark().T_sv(), Camera().calibration(), fo);
  ASSERT_TRUE(l.ok());
  EXPECT_EQ(l->inliers.num_inliers[0].item<int64_t>(), 11);
  EXPECT_EQ(l->pose.item<double>(), 0.0);
}

// The whole chain from random FeatNets to the losses is differentiable with finite gradients.
TEST(PairPipelineTest, GradientsThroughFeatNetAreFinite) {
  FeatNet net;
  net->train();
  at::Tensor src_img = testing::Rand({2, 3, kH, kW}, 3);
  at::Tensor tgt_img = testing::Rand({2, 3, kH, kW}, 4);
  at::Tensor disp_s = testing::Rand({2, kH, kW}, 5, 2.0, 20.0);
  at::Tensor disp_t = testing::Rand({2, kH, kW}, 6, 2.0, 20.0);
  FeatNetOutput so = net->forward(src_img), to = net->forward(tgt_img);
  StatusOr<PairMatches> m = MatchPair(so, to, disp_s, disp_t, Camera(), MatcherOptions());
  ASSERT_TRUE(m.ok()) << m.status();
  const SE3 T(Eigen::Matrix3d::Identity(), Eigen::Vector3d(0.1, 0, -0.2));
  const at::Tensor Tb =
      Se3ToTensor(T, at::TensorOptions().dtype(at::kFloat)).unsqueeze(0).repeat({2, 1, 1});
  FeatureLossOptions fo;
  fo.inliers.check = OutlierCheck::k3d;
  fo.inliers.tolerance = 1e6;  // every valid match counts
  StatusOr<FeatureLosses> l = ComputeFeatureLosses(*m, Tb, CameraMounting::InTheDark().T_sv(),
                                                   Camera().calibration(), fo);
  ASSERT_TRUE(l.ok()) << l.status();
  ASSERT_EQ(l->num_usable, 2);
  at::Tensor total = 10.0 * l->pose + 2.0 * l->keypoint;
  ASSERT_TRUE(testing::AllFinite(total));
  total.backward();
  int nonzero = 0;
  for (const auto& p : net->named_parameters()) {
    ASSERT_TRUE(p.value().grad().defined()) << p.key();
    EXPECT_TRUE(testing::AllFinite(p.value().grad())) << p.key();
    nonzero += p.value().grad().abs().sum().item<double>() > 0;
  }
  EXPECT_GT(nonzero, static_cast<int>(net->parameters().size()) / 2);
}

}  // namespace
}  // namespace noctua
