#include "core/models/pose_losses.h"

#include <cmath>

#include <ATen/ATen.h>
#include <gtest/gtest.h>

#include "core/geometry/frames.h"
#include "core/models/stereo_points.h"
#include "tests/models/test_util.h"

namespace noctua {
namespace {

SE3 Pose(double x, double y, double z, double rx, double ry, double rz) {
  return SE3::Exp((Vector6d() << x, y, z, rx, ry, rz).finished());
}

at::Tensor Batch(const std::vector<SE3>& Ts) {
  std::vector<at::Tensor> v;
  for (const SE3& T : Ts) v.push_back(Se3ToTensor(T, at::TensorOptions().dtype(at::kDouble)));
  return at::stack(v, 0);
}

Eigen::Vector3d Row(const at::Tensor& p, int b, int i) {
  return {p[b][i][0].item<double>(), p[b][i][1].item<double>(), p[b][i][2].item<double>()};
}

TEST(PoseLossesTest, GroundTruthInliersMatchHandErrorsForEveryCheck) {
  const SE3 T_sv = CameraMounting::InTheDark().T_sv();
  const SE3 T = Pose(0.5, -0.2, 1.0, 0.02, -0.05, 0.1);
  at::Tensor src = testing::Rand({1, 40, 3}, 1, -5, 5, at::kDouble);
  src.select(-1, 2).add_(15);  // in front of the camera
  at::Tensor noise = testing::Randn({1, 40, 3}, 2, at::kDouble) * 2.0;
  at::Tensor tgt = TransformPoints(Batch({T}), src) + noise;
  at::Tensor valid = at::ones({1, 40}, at::TensorOptions().dtype(at::kBool));
  valid[0][3] = false;
  StereoCalibration calib;
  const Eigen::Matrix3d R_vs = T_sv.rotation().transpose();
  for (OutlierCheck check : {OutlierCheck::kStereo, OutlierCheck::kPlanar, OutlierCheck::k3d,
                             OutlierCheck::k2d}) {
    GroundTruthInlierOptions o;
    o.check = check;
    o.tolerance = check == OutlierCheck::k2d ? 50.0 : check == OutlierCheck::kStereo ? 60.0 : 2.5;
    StatusOr<GroundTruthInliers> r =
        FindGroundTruthInliers(src, tgt, valid, Batch({T}), T_sv, calib, o);
    ASSERT_TRUE(r.ok()) << r.status();
    int count = 0;
    for (int i = 0; i < 40; ++i) {
      const Eigen::Vector3d gt = T * Row(src, 0, i), q = Row(tgt, 0, i);
      double err = 0;
      if (check == OutlierCheck::kPlanar) {
        err = (R_vs * (gt - q)).head<2>().norm();
      } else if (check == OutlierCheck::k3d) {
        err = (gt - q).norm();
      } else if (check == OutlierCheck::kStereo) {
        const StereoCamera cam = *StereoCamera::Create(calib);
        err = (cam.Project(gt) - cam.Project(q)).norm();  // (u, v, d)
      } else {
        const StereoCamera cam = *StereoCamera::Create(calib);
        err = (cam.Project(gt).head<2>() - cam.Project(q).head<2>()).norm();
      }
      EXPECT_NEAR(r->error[0][i].item<double>(), err, 1e-9);
      const bool in = i != 3 && err < o.tolerance;
      EXPECT_EQ(r->inliers[0][i].item<bool>(), in) << i;
      count += in;
    }
    EXPECT_EQ(r->num_inliers[0].item<int64_t>(), count);
    EXPECT_EQ(r->usable[0].item<bool>(), count >= 6);
    EXPECT_GT(count, 6);
    EXPECT_LT(count, 39);  // the check rejects something
  }
}

TEST(PoseLossesTest, TooFewInliersMakeAPairUnusable) {
  at::Tensor src = testing::Randn({2, 10, 3}, 3, at::kDouble);
  at::Tensor tgt = src.clone();
  tgt[1].add_(100);  // every match of pair 1 is an outlier
  at::Tensor valid = at::ones({2, 10}, at::TensorOptions().dtype(at::kBool));
  GroundTruthInlierOptions o;
  o.check = OutlierCheck::k3d;
  o.tolerance = 1.0;
  StatusOr<GroundTruthInliers> r = FindGroundTruthInliers(
      src, tgt, valid, Batch({SE3(), SE3()}), SE3(), StereoCalibration(), o);
  ASSERT_TRUE(r.ok());
  EXPECT_TRUE(r->usable[0].item<bool>());
  EXPECT_FALSE(r->usable[1].item<bool>());
  EXPECT_EQ(r->num_inliers[1].item<int64_t>(), 0);
}

TEST(PoseLossesTest, KeypointLossIsTheSumOrMeanOverInliers) {
  const SE3 T = Pose(1, 2, 3, 0.1, 0.2, 0.3);
  at::Tensor src = testing::Randn({1, 8, 3}, 4, at::kDouble);
  at::Tensor tgt = testing::Randn({1, 8, 3}, 5, at::kDouble);
  at::Tensor inl = at::zeros({1, 8}, at::TensorOptions().dtype(at::kBool));
  for (int i : {1, 4, 6}) inl[0][i] = true;
  tgt[0][0][0] = std::nan("");  // an outlier's NaN must not leak
  double sum = 0;
  for (int i : {1, 4, 6}) sum += (T * Row(src, 0, i) - Row(tgt, 0, i)).squaredNorm();
  StatusOr<at::Tensor> s = KeypointLossPerPair(src, tgt, Batch({T}), inl, LossReduction::kSum);
  StatusOr<at::Tensor> m = KeypointLossPerPair(src, tgt, Batch({T}), inl, LossReduction::kMean);
  ASSERT_TRUE(s.ok() && m.ok());
  EXPECT_NEAR((*s)[0].item<double>(), sum, 1e-10);
  EXPECT_NEAR((*m)[0].item<double>(), sum / 9.0, 1e-10);
  at::Tensor none = at::zeros({1, 8}, at::TensorOptions().dtype(at::kBool));
  EXPECT_EQ((*KeypointLossPerPair(src, tgt, Batch({T}), none, LossReduction::kMean))[0]
                .item<double>(),
            0.0);
}

TEST(PoseLossesTest, PoseLossMatchesTheEquationWithTheRotationWeight) {
  const SE3 gt = Pose(1, -2, 0.5, 0.1, 0.0, -0.2);
  const SE3 est = Pose(1.1, -1.8, 0.4, 0.12, 0.01, -0.25);
  BatchedPose e;
  at::Tensor M = Se3ToTensor(est, at::TensorOptions().dtype(at::kDouble));
  e.rotation = M.narrow(0, 0, 3).narrow(1, 0, 3).unsqueeze(0);
  e.translation = M.narrow(0, 0, 3).select(1, 3).unsqueeze(0);
  const double trans = (gt.translation() - est.translation()).squaredNorm();
  const double rot =
      (gt.rotation() * est.rotation().transpose() - Eigen::Matrix3d::Identity()).squaredNorm();
  StatusOr<at::Tensor> s = PoseLossPerPair(e, Batch({gt}), 10.0, LossReduction::kSum);
  StatusOr<at::Tensor> m = PoseLossPerPair(e, Batch({gt}), 10.0, LossReduction::kMean);
  ASSERT_TRUE(s.ok() && m.ok());
  EXPECT_NEAR((*s)[0].item<double>(), trans + 10 * rot, 1e-12);
  EXPECT_NEAR((*m)[0].item<double>(), trans / 3 + 10 * rot / 9, 1e-12);
  EXPECT_GT(rot, 1e-4);
}

TEST(PoseLossesTest, EstimateRecoversTheTruthAndSkipsUnusablePairs) {
  const SE3 T = Pose(0.4, -0.3, 2.0, 0.05, 0.1, -0.08);
  at::Tensor src = testing::Randn({3, 30, 3}, 6, at::kDouble) * 5;
  at::Tensor tgt = TransformPoints(Batch({T, T, T}), src);
  at::Tensor w = testing::Rand({3, 30}, 7, 0.1, 1.0, at::kDouble);
  w[1].zero_();  // degenerate: must not enter the SVD
  at::Tensor usable = at::tensor({1, 0, 1}, at::TensorOptions().dtype(at::kLong)).to(at::kBool);
  at::Tensor src_g = src.clone().set_requires_grad(true);
  StatusOr<BatchedPose> p = EstimatePoseUsable(src_g, tgt, w, usable);
  ASSERT_TRUE(p.ok()) << p.status();
  for (int b : {0, 2}) {
    const SE3 got = TensorToSe3(PoseMatrices(*p)[b]);
    EXPECT_LT(SE3::RotationAngle(got, T), 1e-9);
    EXPECT_LT(SE3::TranslationDistance(got, T), 1e-9);
  }
  const SE3 ident = TensorToSe3(PoseMatrices(*p)[1]);
  EXPECT_LT(SE3::RotationAngle(ident, SE3()), 1e-15);
  StatusOr<at::Tensor> l = PoseLossPerPair(*p, Batch({Pose(0.5, 0, 2, 0, 0.1, 0), T, T}), 10.0,
                                           LossReduction::kSum);
  ASSERT_TRUE(l.ok());
  at::Tensor loss = MeanOverPairs(*l, usable);
  // Pairs 0 and 2 count (2's estimate is exact: loss 0), pair 1 as 0, over all three pairs.
  EXPECT_NEAR(loss.item<double>(), ((*l)[0].item<double>() + (*l)[2].item<double>()) / 3, 1e-12);
  loss.backward();
  EXPECT_TRUE(testing::AllFinite(src_g.grad()));
  EXPECT_EQ(src_g.grad()[1].abs().sum().item<double>(), 0.0);
  EXPECT_GT(src_g.grad()[0].abs().sum().item<double>(), 0.0);
  // No usable pair: a zero loss.
  at::Tensor none = at::zeros({3}, at::TensorOptions().dtype(at::kBool));
  EXPECT_EQ(MeanOverPairs(*l, none).item<double>(), 0.0);
}


// The pixel keypoint loss against StereoCamera::Project, squared below the Huber corner and
// linear (2 c e - c^2) above it; with the corner at 0 it is the plain mean square.
TEST(PoseLossesTest, ReprojectionKeypointLossWithHuberMatchesHandValues) {
  const StereoCamera cam = *StereoCamera::Create(StereoCalibration{});
  const SE3 T = Pose(0.1, 0.0, -0.8, 0.0, 0.02, 0.0);
  at::Tensor src = testing::Rand({1, 6, 3}, 7, -4, 4, at::kDouble);
  src.select(-1, 2).add_(12);
  at::Tensor tgt = TransformPoints(Batch({T}), src);
  // Move target points sideways by known pixel amounts at their own depth.
  const double shift_px[6] = {0.5, 1.0, 2.0, 4.0, 10.0, 40.0};
  for (int i = 0; i < 6; ++i) {
    const double z = tgt[0][i][2].item<double>();
    tgt[0][i][0] += shift_px[i] * z / cam.calibration().fu;
  }
  at::Tensor all = at::ones({1, 6}, at::TensorOptions().dtype(at::kBool));
  const double c = 3.0;
  double plain = 0, huber = 0;
  for (double e : shift_px) {
    plain += e * e;
    huber += e <= c ? e * e : 2 * c * e - c * c;
  }
  StatusOr<at::Tensor> a = KeypointLossPerPair(src, tgt, Batch({T}), all, LossReduction::kMean,
                                               KeypointLoss::kReprojection, cam.calibration());
  StatusOr<at::Tensor> b = KeypointLossPerPair(src, tgt, Batch({T}), all, LossReduction::kSum,
                                               KeypointLoss::kReprojection, cam.calibration(), c);
  ASSERT_TRUE(a.ok() && b.ok()) << a.status() << b.status();
  EXPECT_NEAR((*a)[0].item<double>(), plain / 12.0, 1e-6);
  EXPECT_NEAR((*b)[0].item<double>(), huber, 1e-6);
  // The gradient of the Huber part is bounded: d/du of 2 c e is 2 c for the 40 px match.
  at::Tensor t = tgt.clone().requires_grad_(true);
  at::Tensor l = *KeypointLossPerPair(src, t, Batch({T}), all, LossReduction::kSum,
                                      KeypointLoss::kReprojection, cam.calibration(), c);
  l.sum().backward();
  const double du_dx = cam.calibration().fu / tgt[0][5][2].item<double>();
  EXPECT_NEAR(t.grad()[0][5][0].item<double>(), 2 * c * du_dx, 1e-6);
}

// A visible match: the source has depth, the true point lands inside the target image in
// front of the camera, and the target's disparity there agrees with it.
TEST(PoseLossesTest, VisibleMatchesNeedAnUnoccludedTrueCorrespondenceInTheImage) {
  StereoCalibration c;
  c.fu = c.fv = 100;
  c.cu = 31.5;
  c.cv = 23.5;
  c.baseline = 0.5;
  const SE3 T = Pose(0.0, 0.0, -1.0, 0.0, 0.0, 0.0);  // 1 m forward
  // Five source points, 10 m ahead (5 px of disparity after the motion: 50 / 9 = 5.56).
  at::Tensor src = at::tensor({0.0, 0.0, 10.0, 1.0, 0.5, 10.0, -2.0, 0.0, 10.0, 0.0, 0.0, 10.0,
                               40.0, 0.0, 10.0}, at::kDouble)
                       .view({1, 5, 3});
  at::Tensor valid = at::ones({1, 5}, at::TensorOptions().dtype(at::kBool));
  valid[0][3] = false;  // no source depth
  at::Tensor disp = at::full({1, 48, 64}, 50.0 / 9.0, at::kDouble);
  // Point 1 projects to (u, v) = (31.5 + 100 / 9, 23.5 + 50 / 9) = (42.6, 29.1): occlude it.
  disp[0][29][43] = 12.0;
  StatusOr<at::Tensor> v = FindVisibleMatches(src, valid, Batch({T}), disp, c, 1.0);
  ASSERT_TRUE(v.ok()) << v.status();
  EXPECT_TRUE((*v)[0][0].item<bool>());   // visible
  EXPECT_FALSE((*v)[0][1].item<bool>());  // hidden behind something nearer
  EXPECT_TRUE((*v)[0][2].item<bool>());
  EXPECT_FALSE((*v)[0][3].item<bool>());  // no depth at the source
  EXPECT_FALSE((*v)[0][4].item<bool>());  // outside the target image (u = 476)
}

}  // namespace
}  // namespace noctua
