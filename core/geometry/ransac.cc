#include "core/geometry/ransac.h"

#include <algorithm>
#include <cmath>
#include <random>

#include <fmt/format.h>

#include "core/geometry/stereo_refine.h"
#include "core/geometry/svd_pose.h"
#include "core/util/cancellation.h"

namespace noctua {
namespace {

// Unbiased integer in [0, n) from a 64-bit engine. std::uniform_int_distribution is
// implementation-defined; this keeps results identical across standard libraries.
uint64_t UniformBelow(std::mt19937_64& rng, uint64_t n) {
  const uint64_t limit = UINT64_MAX - (UINT64_MAX % n);
  uint64_t x;
  do {
    x = rng();
  } while (x >= limit);
  return x % n;
}

struct Score {
  int inliers = 0;
  double residual = 0;  // sum of squared errors of the inliers, to break ties
  bool Better(const Score& o) const {
    return inliers > o.inliers || (inliers == o.inliers && residual < o.residual);
  }
};

// The squared error of a correspondence under a model, in the metric's units.
class InlierTest {
 public:
  InlierTest(const RansacOptions& o, const StereoCalibration* camera)
      : reprojection_(o.Metric() == InlierMetric::kReprojection) {
    const double thr = reprojection_ ? o.inlier_threshold_px : o.inlier_threshold;
    threshold_sq_ = thr * thr;
    if (camera != nullptr) {
      fu_ = camera->fu;
      fv_ = camera->fv;
      fub_ = camera->fu * camera->baseline;
    }
  }
  double threshold_sq() const { return threshold_sq_; }
  // +inf where the transformed point is not in front of the camera.
  double SquaredError(const Eigen::Vector3d& p, const Eigen::Vector3d& q) const {
    if (!reprojection_) return (p - q).squaredNorm();
    if (!(p.z() > 0) || !(q.z() > 0)) return INFINITY;
    const double du = fu_ * (p.x() / p.z() - q.x() / q.z());
    const double dv = fv_ * (p.y() / p.z() - q.y() / q.z());
    const double dd = fub_ * (1.0 / p.z() - 1.0 / q.z());
    return du * du + dv * dv + dd * dd;
  }

 private:
  bool reprojection_;
  double threshold_sq_ = 0;
  double fu_ = 0, fv_ = 0, fub_ = 0;
};

Score Evaluate(const SE3& T, const Eigen::Matrix3Xd& P, const Eigen::Matrix3Xd& Q,
               const std::vector<int>& candidates, const InlierTest& test,
               std::vector<int>* inliers) {
  Score s;
  if (inliers) inliers->clear();
  const Eigen::Matrix3d& R = T.rotation();
  const Eigen::Vector3d& t = T.translation();
  const double threshold_sq = test.threshold_sq();
  for (int i : candidates) {
    const double e = test.SquaredError(R * P.col(i) + t, Q.col(i));
    if (e < threshold_sq) {
      ++s.inliers;
      s.residual += e;
      if (inliers) inliers->push_back(i);
    }
  }
  return s;
}

int RequiredIterations(double inlier_ratio, int sample_size, double confidence) {
  const double p_clean = std::pow(inlier_ratio, sample_size);
  if (p_clean >= 1.0) return 1;
  if (!(p_clean > 0.0)) return INT32_MAX;
  // log1p: for a clean-sample probability below 1e-16, log(1 - p) is 0 and the ratio -inf
  // (whose conversion to int is undefined; UBSan caught it in `noctua demo`).
  const double n = std::log1p(-confidence) / std::log1p(-p_clean);
  if (!(n < static_cast<double>(INT32_MAX))) return INT32_MAX;
  return std::max(1, static_cast<int>(std::ceil(n)));
}

}  // namespace

StatusOr<InlierMetric> ParseInlierMetric(std::string_view s) {
  if (s == "reprojection") return InlierMetric::kReprojection;
  if (s == "euclidean") return InlierMetric::kEuclidean;
  return InvalidArgumentError(
      fmt::format("ransac.inlier_metric: '{}' is not one of reprojection, euclidean", s));
}

std::string_view InlierMetricName(InlierMetric m) {
  return m == InlierMetric::kReprojection ? "reprojection" : "euclidean";
}

InlierMetric RansacOptions::Metric() const {
  StatusOr<InlierMetric> m = ParseInlierMetric(inlier_metric);
  return m.ok() ? *m : InlierMetric::kReprojection;
}

std::string_view RansacOutcomeName(RansacOutcome outcome) {
  switch (outcome) {
    case RansacOutcome::kSuccess: return "localized";
    case RansacOutcome::kTooFewPoints: return "too few points";
    case RansacOutcome::kDegenerate: return "degenerate samples";
    case RansacOutcome::kTooFewInliers: return "too few inliers";
    case RansacOutcome::kPoorlyConstrained: return "poorly constrained";
  }
  return "unknown";
}

Status RansacOptions::Validate() const {
  if (iterations < 1) return InvalidArgumentError("ransac.iterations: must be >= 1");
  if (sample_size < 3) return InvalidArgumentError("ransac.sample_size: must be >= 3");
  NOCTUA_RETURN_IF_ERROR(ParseInlierMetric(inlier_metric).status());
  if (!std::isfinite(inlier_threshold) || inlier_threshold <= 0) {
    return InvalidArgumentError("ransac.inlier_threshold: must be finite and > 0");
  }
  if (!std::isfinite(inlier_threshold_px) || inlier_threshold_px <= 0) {
    return InvalidArgumentError("ransac.inlier_threshold_px: must be finite and > 0");
  }
  if (!(early_exit_ratio > 0 && early_exit_ratio <= 1.0)) {
    return InvalidArgumentError("ransac.early_exit_ratio: must be in (0, 1]");
  }
  if (min_inliers < 3) return InvalidArgumentError("ransac.min_inliers: must be >= 3");
  if (!(confidence > 0 && confidence < 1.0)) {
    return InvalidArgumentError("ransac.confidence: must be in (0, 1)");
  }
  if (max_iterations < iterations) {
    return InvalidArgumentError("ransac.max_iterations: must be >= ransac.iterations");
  }
  if (refit_rounds < 1) return InvalidArgumentError("ransac.refit_rounds: must be >= 1");
  if (!std::isfinite(max_translation_sigma) || max_translation_sigma < 0) {
    return InvalidArgumentError("ransac.max_translation_sigma: must be finite and >= 0");
  }
  return Status::Ok();
}

void RansacOptions::VisitFields(FieldVisitor& v) {
  v.Field("iterations", iterations, "hypotheses drawn (the minimum when adaptive)");
  v.Field("sample_size", sample_size, "correspondences per hypothesis");
  v.Field("inlier_metric", inlier_metric,
          "how a match fits a pose: reprojection (stereo (u, v, d) error in pixels, "
          "depth-aware) or euclidean (3D error in metres, the public code's)");
  v.Field("inlier_threshold_px", inlier_threshold_px,
          "reprojection: error below which a match is an inlier (pixels)");
  v.Field("inlier_threshold", inlier_threshold,
          "euclidean: 3D error below which a match is an inlier (m; public 4.0)");
  v.Field("early_exit_ratio", early_exit_ratio, "stop once this inlier fraction is reached");
  v.Field("min_inliers", min_inliers, "fewer inliers: the pair is reported as not localized");
  v.Field("adaptive", adaptive, "raise the iteration count from the observed inlier ratio");
  v.Field("confidence", confidence, "adaptive: probability of drawing one clean sample");
  v.Field("max_iterations", max_iterations, "adaptive: upper bound on hypotheses");
  v.Field("local_refinement", local_refinement, "refit each new best hypothesis on its inliers");
  v.Field("refit_rounds", refit_rounds, "refits of the final pose on its inliers");
  v.Field("refine_reprojection", refine_reprojection,
          "reprojection metric: refine the final pose by Gauss-Newton on the reprojection error");
  v.Field("max_translation_sigma", max_translation_sigma,
          "fail a pose whose translation standard deviation exceeds this (m; 0: no check; "
          "needs the reprojection refinement)");
  v.Field("seed", seed, "random seed (results are reproducible for a seed)");
}

StatusOr<RansacResult> RunRansac(const Eigen::Matrix3Xd& P, const Eigen::Matrix3Xd& Q,
                                 const Eigen::VectorXd& w, const RansacOptions& opt,
                                 const StereoCalibration* camera) {
  NOCTUA_RETURN_IF_ERROR(opt.Validate());
  if (opt.Metric() == InlierMetric::kReprojection) {
    if (camera == nullptr) {
      return InvalidArgumentError(
          "ransac: inlier_metric reprojection needs the camera calibration");
    }
    NOCTUA_RETURN_IF_ERROR(camera->Validate().WithContext("ransac camera"));
  }
  const Eigen::Index n = P.cols();
  if (Q.cols() != n || w.size() != n) {
    return InvalidArgumentError(fmt::format("ransac: {} source points, {} target points, {} weights",
                                            n, Q.cols(), w.size()));
  }
  if (!P.allFinite() || !Q.allFinite()) return InvalidArgumentError("ransac: non-finite points");
  std::vector<int> candidates;
  candidates.reserve(static_cast<size_t>(n));
  for (Eigen::Index i = 0; i < n; ++i) {
    if (!std::isfinite(w(i)) || w(i) < 0) {
      return InvalidArgumentError(
          fmt::format("ransac: weights[{}] = {} must be finite and >= 0", i, w(i)));
    }
    if (w(i) > 0) candidates.push_back(static_cast<int>(i));
  }

  RansacResult result;
  result.inlier_mask.assign(static_cast<size_t>(n), 0);
  result.num_candidates = static_cast<int>(candidates.size());
  const int m = static_cast<int>(candidates.size());
  if (m < opt.sample_size || m < opt.min_inliers) {
    result.outcome = RansacOutcome::kTooFewPoints;
    return result;
  }

  const InlierTest test(opt, camera);
  std::mt19937_64 rng(static_cast<uint64_t>(opt.seed));
  std::vector<int> pool = candidates;  // partially shuffled for each sample
  std::vector<int> sample(static_cast<size_t>(opt.sample_size));
  std::vector<int> inliers, best_inliers;
  Score best;
  bool have_model = false;
  SE3 best_T;
  int needed = opt.iterations;
  int it = 0;
  while (it < needed) {
    // Each iteration scores every candidate: a server request asks every 64 whether it is
    // still wanted (core/util/cancellation.h).
    if (it % 64 == 0) NOCTUA_RETURN_IF_ERROR(CheckCancelled("ransac"));
    ++it;
    for (int k = 0; k < opt.sample_size; ++k) {  // partial Fisher-Yates: k-th pick
      const int j = k + static_cast<int>(UniformBelow(rng, static_cast<uint64_t>(m - k)));
      std::swap(pool[static_cast<size_t>(k)], pool[static_cast<size_t>(j)]);
      sample[static_cast<size_t>(k)] = pool[static_cast<size_t>(k)];
    }
    StatusOr<SE3> T = WeightedSvdPoseSubset(P, Q, w, sample);
    if (!T.ok()) continue;  // degenerate sample
    Score s = Evaluate(*T, P, Q, candidates, test, &inliers);
    if (!have_model || s.Better(best)) {
      have_model = true;
      best = s;
      best_T = *T;
      best_inliers = inliers;
      if (opt.local_refinement && static_cast<int>(inliers.size()) >= opt.sample_size) {
        StatusOr<SE3> refined = WeightedSvdPoseSubset(P, Q, w, inliers);
        if (refined.ok()) {
          Score rs = Evaluate(*refined, P, Q, candidates, test, &inliers);
          if (rs.Better(best)) {
            best = rs;
            best_T = *refined;
            best_inliers = inliers;
          }
        }
      }
      const double ratio = static_cast<double>(best.inliers) / m;
      if (ratio > opt.early_exit_ratio) break;
      if (opt.adaptive) {
        needed = std::clamp(RequiredIterations(ratio, opt.sample_size, opt.confidence),
                            opt.iterations, opt.max_iterations);
      }
    }
  }
  result.iterations = it;
  if (!have_model) {
    result.outcome = RansacOutcome::kDegenerate;
    return result;
  }
  result.num_inliers = best.inliers;
  if (best.inliers < opt.min_inliers) {
    result.outcome = RansacOutcome::kTooFewInliers;
    return result;
  }

  // The final pose, refit on all inliers until the inlier set stops changing: by maximum
  // likelihood under pixel noise (Gauss-Newton on the reprojection error) where the metric
  // is the reprojection error, else (or where that is degenerate) by weighted SVD. The SVD
  // is not run before Gauss-Newton: its 3D least squares lets one far match's depth error
  // drag the pose until true inliers fall out of the set.
  bool refined = false;
  if (opt.Metric() == InlierMetric::kReprojection && opt.refine_reprojection) {
    for (int round = 0; round < opt.refit_rounds; ++round) {
      StatusOr<StereoRefinement> r =
          RefinePoseStereo(P, Q, w, best_inliers, *camera, best_T, /*max_iterations=*/10);
      if (!r.ok()) break;  // degenerate for Gauss-Newton: the SVD below
      Score s = Evaluate(r->T, P, Q, candidates, test, &inliers);
      if (s.inliers < opt.min_inliers) break;
      const bool stable = inliers == best_inliers;
      refined = true;
      best_T = r->T;
      best = s;
      result.rms_px = r->rms_px;
      result.translation_sigma = r->translation_sigma;
      best_inliers = inliers;
      if (stable) break;
    }
  }
  for (int round = 0; !refined && round < opt.refit_rounds; ++round) {
    StatusOr<SE3> refit = WeightedSvdPoseSubset(P, Q, w, best_inliers);
    if (!refit.ok()) break;  // inliers degenerate: keep the sample's model
    Score s = Evaluate(*refit, P, Q, candidates, test, &inliers);
    const bool stable = inliers == best_inliers;
    if (s.inliers < opt.min_inliers) break;
    best_T = *refit;
    best = s;
    best_inliers = inliers;
    if (stable) break;
  }
  result.num_inliers = best.inliers;
  if (best.inliers < opt.min_inliers) {
    result.outcome = RansacOutcome::kTooFewInliers;
    return result;
  }
  if (opt.max_translation_sigma > 0 && opt.Metric() == InlierMetric::kReprojection &&
      opt.refine_reprojection &&
      (!refined || !(result.translation_sigma <= opt.max_translation_sigma))) {
    result.outcome = RansacOutcome::kPoorlyConstrained;
    return result;
  }
  result.outcome = RansacOutcome::kSuccess;
  result.T = best_T;
  for (int i : best_inliers) result.inlier_mask[static_cast<size_t>(i)] = 1;
  return result;
}

}  // namespace noctua
