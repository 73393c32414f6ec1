#include "core/models/soft_matcher.h"

#include <cmath>

#include <ATen/ATen.h>
#include <gtest/gtest.h>

#include "core/models/feature_ops.h"
#include "tests/models/test_util.h"

namespace noctua {
namespace {

// ZNCC of raw vectors, by hand.
double HandZncc(const std::vector<double>& a, const std::vector<double>& b) {
  const size_t n = a.size();
  double ma = 0, mb = 0;
  for (size_t i = 0; i < n; ++i) {
    ma += a[i] / n;
    mb += b[i] / n;
  }
  double sab = 0, saa = 0, sbb = 0;
  for (size_t i = 0; i < n; ++i) {
    sab += (a[i] - ma) * (b[i] - mb);
    saa += (a[i] - ma) * (a[i] - ma);
    sbb += (b[i] - mb) * (b[i] - mb);
  }
  return sab / std::sqrt(saa * sbb);
}

TEST(SoftMatcherTest, DenseZnccEqualsAnExplicitPerPairComputation) {
  const int B = 2, N = 3, C = 7, H = 4, W = 5;
  at::Tensor raw_src = testing::Randn({B, N, C}, 1, at::kDouble) * 2 + 0.5;
  at::Tensor tgt = testing::Randn({B, C, H, W}, 2, at::kDouble) * 1.5 - 0.3;
  StatusOr<at::Tensor> z = DenseZncc(NormaliseDescriptors(raw_src, -1), tgt);
  ASSERT_TRUE(z.ok()) << z.status();
  ASSERT_TRUE(z->sizes().equals({B, N, H * W}));
  auto zs = z->accessor<double, 3>();
  auto s = raw_src.accessor<double, 3>();
  auto t = tgt.accessor<double, 4>();
  for (int b = 0; b < B; ++b)
    for (int i = 0; i < N; ++i)
      for (int v = 0; v < H; ++v)
        for (int u = 0; u < W; ++u) {
          std::vector<double> a(C), c(C);
          for (int k = 0; k < C; ++k) {
            a[k] = s[b][i][k];
            c[k] = t[b][k][v][u];
          }
          EXPECT_NEAR(zs[b][i][v * W + u], HandZncc(a, c), 1e-9);
        }
}

TEST(SoftMatcherTest, APeakedSoftmaxReturnsTheArgMaxPixel) {
  const int C = 960, H = 12, W = 16;
  at::Tensor tgt = testing::Randn({1, C, H, W}, 3);
  // Source keypoints carry the descriptors of target pixels (u, v) = (3, 2), (15, 11), (7, 6).
  const int us[] = {3, 15, 7}, vs[] = {2, 11, 6};
  at::Tensor src = at::stack({tgt[0].select(1, vs[0]).select(1, us[0]),
                              tgt[0].select(1, vs[1]).select(1, us[1]),
                              tgt[0].select(1, vs[2]).select(1, us[2])}, 0).unsqueeze(0);
  src = NormaliseDescriptors(src, -1);
  for (int64_t chunk : {int64_t{0}, int64_t{50}}) {
    StatusOr<at::Tensor> q = chunk == 0 ? SoftArgmaxNaive(src, tgt, 100.0)
                                        : SoftArgmaxChunked(src, tgt, 100.0, chunk);
    ASSERT_TRUE(q.ok()) << q.status();
    for (int i = 0; i < 3; ++i) {
      EXPECT_NEAR((*q)[0][i][0].item<double>(), us[i], 1e-3) << "chunk " << chunk;
      EXPECT_NEAR((*q)[0][i][1].item<double>(), vs[i], 1e-3) << "chunk " << chunk;
    }
  }
  // With a tiny temperature the softmax is flat: the mean pixel coordinate.
  StatusOr<at::Tensor> flat = SoftArgmaxChunked(src, tgt, 1e-6, 37);
  ASSERT_TRUE(flat.ok());
  EXPECT_NEAR((*flat)[0][0][0].item<double>(), (W - 1) / 2.0, 1e-3);
  EXPECT_NEAR((*flat)[0][0][1].item<double>(), (H - 1) / 2.0, 1e-3);
}

// Values and gradients of the chunked matcher equal the naive one for chunk sizes that do and
// do not divide H W, including one chunk and single-pixel chunks.
TEST(SoftMatcherTest, ChunkedEqualsNaiveInValuesAndGradients) {
  const int B = 2, N = 5, C = 16, H = 6, W = 8;
  for (at::ScalarType dt : {at::kDouble, at::kFloat}) {
    at::Tensor src0 = NormaliseDescriptors(testing::Randn({B, N, C}, 4, dt), -1);
    at::Tensor tgt0 = testing::Randn({B, C, H, W}, 5, dt);
    at::Tensor probe = testing::Randn({B, N, 2}, 6, dt);
    const double tau = 7.0;  // a softmax that is neither flat nor one-hot
    at::Tensor s1 = src0.clone().set_requires_grad(true), t1 = tgt0.clone().set_requires_grad(true);
    StatusOr<at::Tensor> q1 = SoftArgmaxNaive(s1, t1, tau);
    ASSERT_TRUE(q1.ok());
    (*q1 * probe).sum().backward();
    const double tol = dt == at::kDouble ? 1e-10 : 2e-4;
    for (int64_t chunk : {int64_t{1}, int64_t{7}, int64_t{16}, int64_t{48}, int64_t{1000}}) {
      at::Tensor s2 = src0.clone().set_requires_grad(true);
      at::Tensor t2 = tgt0.clone().set_requires_grad(true);
      StatusOr<at::Tensor> q2 = SoftArgmaxChunked(s2, t2, tau, chunk);
      ASSERT_TRUE(q2.ok()) << q2.status();
      (*q2 * probe).sum().backward();
      EXPECT_LE(testing::MaxAbsDiff(*q1, *q2), tol) << "chunk " << chunk;
      EXPECT_LE(testing::MaxAbsDiff(s1.grad(), s2.grad()), tol) << "chunk " << chunk;
      EXPECT_LE(testing::MaxAbsDiff(t1.grad(), t2.grad()), tol) << "chunk " << chunk;
    }
  }
}

TEST(SoftMatcherTest, ChunkedGradientMatchesFiniteDifferences) {
  const int B = 1, N = 2, C = 6, H = 3, W = 4;
  at::Tensor src = NormaliseDescriptors(testing::Randn({B, N, C}, 7, at::kDouble), -1);
  at::Tensor tgt = testing::Randn({B, C, H, W}, 8, at::kDouble);
  at::Tensor probe = testing::Randn({B, N, 2}, 9, at::kDouble);
  auto f = [&](const at::Tensor& s, const at::Tensor& t) {
    return (*SoftArgmaxChunked(s, t, 3.0, 5) * probe).sum().item<double>();
  };
  at::Tensor t = tgt.clone().set_requires_grad(true);
  (*SoftArgmaxChunked(src, t, 3.0, 5) * probe).sum().backward();
  auto g = t.grad().accessor<double, 4>();
  const double h = 1e-6;
  for (int c = 0; c < C; c += 2) {
    for (int v = 0; v < H; ++v) {
      at::Tensor tp = tgt.clone(), tm = tgt.clone();
      tp[0][c][v][1] += h;
      tm[0][c][v][1] -= h;
      EXPECT_NEAR(g[0][c][v][1], (f(src, tp) - f(src, tm)) / (2 * h), 1e-6);
    }
  }
}

TEST(SoftMatcherTest, MatchWeightsAndTargetSamplesFollowTheirDefinitions) {
  const int B = 1, N = 4, C = 32, H = 8, W = 10;
  at::Tensor tgt = testing::Randn({B, C, H, W}, 10);
  at::Tensor src = NormaliseDescriptors(testing::Randn({B, N, C}, 11), -1);
  at::Tensor ss = testing::Rand({B, N}, 12);
  at::Tensor ts = testing::Rand({B, 1, H, W}, 13);
  MatcherOptions o;
  o.chunk_pixels = 13;
  StatusOr<SoftMatches> m = MatchDense(src, ss, tgt, ts, o);
  ASSERT_TRUE(m.ok()) << m.status();
  at::Tensor d = NormaliseDescriptors(SampleBilinear(tgt, m->target_points), -1);
  EXPECT_LE(testing::MaxAbsDiff(m->target_descriptors, d), 1e-5);
  at::Tensor s_t = SampleBilinear(ts, m->target_points).squeeze(-1);
  EXPECT_LE(testing::MaxAbsDiff(m->target_scores, s_t), 1e-6);
  at::Tensor zncc = (src * d).sum(-1) / C;
  EXPECT_LE(testing::MaxAbsDiff(m->zncc, zncc), 1e-5);
  EXPECT_LE(testing::MaxAbsDiff(m->weights, 0.5 * (zncc + 1) * ss * s_t), 1e-5);
  EXPECT_GE(m->zncc.min().item<double>(), -1.0 - 1e-5);
  EXPECT_LE(m->zncc.max().item<double>(), 1.0 + 1e-5);
  // Naive and chunked give the same matches.
  o.chunk_pixels = 0;
  StatusOr<SoftMatches> naive = MatchDense(src, ss, tgt, ts, o);
  ASSERT_TRUE(naive.ok());
  EXPECT_LE(testing::MaxAbsDiff(naive->target_points, m->target_points), 1e-4);
  // Shape errors are statuses.
  EXPECT_FALSE(MatchDense(src, ss, tgt.narrow(1, 0, 16), ts, o).ok());
  EXPECT_FALSE(MatchDense(src, ss.narrow(1, 0, 2), tgt, ts, o).ok());
}


// The normaliser (log sum exp of the logits) of the chunked matcher equals the naive one in
// value and in its gradient, alone and mixed with the soft arg-max's.
TEST(SoftMatcherTest, ChunkedNormaliserEqualsNaiveInValuesAndGradients) {
  const int B = 2, N = 4, C = 12, H = 5, W = 7;
  at::Tensor src0 = NormaliseDescriptors(testing::Randn({B, N, C}, 14, at::kDouble), -1);
  at::Tensor tgt0 = testing::Randn({B, C, H, W}, 15, at::kDouble);
  at::Tensor probe = testing::Randn({B, N, 2}, 16, at::kDouble);
  at::Tensor probe_l = testing::Randn({B, N}, 17, at::kDouble);
  auto run = [&](int64_t chunk, at::Tensor* gs, at::Tensor* gt) {
    at::Tensor s = src0.clone().set_requires_grad(true), t = tgt0.clone().set_requires_grad(true);
    StatusOr<SoftArgmax> r = SoftArgmaxWithNormaliser(s, t, 5.0, chunk);
    EXPECT_TRUE(r.ok()) << r.status();
    ((r->points * probe).sum() + (r->log_normaliser * probe_l).sum()).backward();
    *gs = s.grad();
    *gt = t.grad();
    return *r;
  };
  at::Tensor gs0, gt0, gs1, gt1;
  SoftArgmax naive = run(0, &gs0, &gt0);
  SoftArgmax chunked = run(6, &gs1, &gt1);
  // The naive normaliser against an explicit sum over the pixels.
  at::Tensor z = *DenseZncc(src0, tgt0);
  EXPECT_LE(testing::MaxAbsDiff(naive.log_normaliser, (z * 5.0).exp().sum(2).log()), 1e-10);
  EXPECT_LE(testing::MaxAbsDiff(naive.log_normaliser, chunked.log_normaliser), 1e-10);
  EXPECT_LE(testing::MaxAbsDiff(naive.points, chunked.points), 1e-10);
  EXPECT_LE(testing::MaxAbsDiff(gs0, gs1), 1e-10);
  EXPECT_LE(testing::MaxAbsDiff(gt0, gt1), 1e-10);
}

// At a pixel centre the log-probability is log softmax there; between pixels, the log of the
// bilinear mix of the 4 probabilities around the point (computed from the dense ZNCC here).
TEST(SoftMatcherTest, MatchLogProbabilityIsTheSoftmaxAtThePoint) {
  const int B = 1, N = 3, C = 10, H = 4, W = 6;
  const double tau = 4.0;
  at::Tensor src = NormaliseDescriptors(testing::Randn({B, N, C}, 21, at::kDouble), -1);
  at::Tensor tgt = testing::Randn({B, C, H, W}, 22, at::kDouble);
  at::Tensor p = at::softmax(*DenseZncc(src, tgt) * tau, 2);  // (1, 3, 24)
  StatusOr<SoftArgmax> r = SoftArgmaxWithNormaliser(src, tgt, tau, 0);
  ASSERT_TRUE(r.ok());
  at::Tensor pts = at::tensor({2.0, 1.0, 3.25, 2.5, 5.0, 3.0}, at::kDouble).view({1, 3, 2});
  StatusOr<at::Tensor> lp = MatchLogProbability(src, tgt, r->log_normaliser, pts, tau);
  ASSERT_TRUE(lp.ok()) << lp.status();
  auto P = [&](int i, int u, int v) { return p[0][i][v * W + u].item<double>(); };
  EXPECT_NEAR((*lp)[0][0].item<double>(), std::log(P(0, 2, 1)), 1e-10);
  const double mix = 0.75 * 0.5 * P(1, 3, 2) + 0.25 * 0.5 * P(1, 4, 2) + 0.75 * 0.5 * P(1, 3, 3) +
                     0.25 * 0.5 * P(1, 4, 3);
  EXPECT_NEAR((*lp)[0][1].item<double>(), std::log(mix), 1e-10);
  EXPECT_NEAR((*lp)[0][2].item<double>(), std::log(P(2, 5, 3)), 1e-10);  // the last corner
}

}  // namespace
}  // namespace noctua
