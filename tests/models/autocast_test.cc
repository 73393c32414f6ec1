#include "core/models/autocast.h"

#include <ATen/ATen.h>
#include <c10/core/GradMode.h>
#include <gtest/gtest.h>

#include "core/models/featnet.h"
#include "core/models/transnet.h"
#include "tests/models/test_util.h"

namespace noctua {
namespace {

TEST(AutocastScopeTest, NestsAndRestoresThePreviousState) {
  ASSERT_FALSE(AutocastEnabled());
  {
    AutocastScope on(true);
    EXPECT_TRUE(AutocastEnabled());
    {
      AutocastScope off(false);
      EXPECT_FALSE(AutocastEnabled());
      {
        AutocastScope again(true);
        EXPECT_TRUE(AutocastEnabled());
      }
      EXPECT_FALSE(AutocastEnabled());
    }
    EXPECT_TRUE(AutocastEnabled());
  }
  EXPECT_FALSE(AutocastEnabled());
}

TEST(AutocastScopeTest, LeavesCpuComputationInFloat32) {
  // The scope is CUDA autocast: on CPU tensors a matmul stays float32 and exact.
  const at::Tensor a = testing::Randn({8, 16}, 1), b = testing::Randn({16, 4}, 2);
  const at::Tensor ref = at::matmul(a, b);
  AutocastScope on(true);
  const at::Tensor got = at::matmul(a, b);
  EXPECT_EQ(got.scalar_type(), at::kFloat);
  EXPECT_EQ(testing::MaxAbsDiff(got, ref), 0.0);
}

TEST(AutocastScopeTest, InstanceNormOfBf16InputUsesFloat32Statistics) {
  // A bf16 activation (as autocast's convolutions produce) is normalised with float32 mean
  // and variance and returned as bf16: within bf16 rounding of the float32 result.
  InstanceNorm norm(4);
  const at::Tensor x = testing::Randn({2, 4, 12, 10}, 3) * 30 + 100;  // large mean: bf16 trap
  const at::Tensor xb = x.to(at::kBFloat16);
  const at::Tensor ref = norm->forward(xb.to(at::kFloat));
  const at::Tensor got = norm->forward(xb);
  EXPECT_EQ(got.scalar_type(), at::kBFloat16);
  // bf16 keeps 8 significant bits: |y| < 4 rounds by less than 4 * 2^-8.
  EXPECT_LT(testing::MaxAbsDiff(got, ref), 0.02);
  EXPECT_GT(ref.std().item<double>(), 0.9);  // normalised: unit spread, not a constant
}

TEST(AutocastScopeTest, FeatNetHeadsStayFloat32InsideTheScope) {
  c10::NoGradGuard g;
  FeatNet net;
  net->eval();
  const at::Tensor x = testing::Rand({1, 3, 32, 48}, 4);
  const FeatNetOutput ref = net->forward(x);
  AutocastScope on(true);
  const FeatNetOutput got = net->forward(x);
  for (const at::Tensor* t : {&got.detector, &got.scores, &got.descriptors, &got.keypoints,
                              &got.keypoint_descriptors, &got.keypoint_scores}) {
    EXPECT_EQ(t->scalar_type(), at::kFloat);
  }
  EXPECT_LT(testing::MaxAbsDiff(got.keypoints, ref.keypoints), 1e-5);
  EXPECT_LT(testing::MaxAbsDiff(got.keypoint_descriptors, ref.keypoint_descriptors), 1e-5);
  EXPECT_TRUE(AutocastEnabled());  // the heads' float32 island ended with the forward pass
}

}  // namespace
}  // namespace noctua
