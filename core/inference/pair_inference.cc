#include "core/inference/pair_inference.h"

#include <ATen/ATen.h>
#include <fmt/format.h>
#include <opencv2/core.hpp>
#include <torch/csrc/autograd/grad_mode.h>

#include <algorithm>
#include <chrono>
#include <cmath>

#include "core/features/classical_localizer.h"
#include "core/inference/tensor_mat.h"
#include "core/models/autocast.h"
#include "core/models/device_sync.h"
#include "core/models/method_registry.h"
#include "core/models/pair_pipeline.h"
#include "core/models/tensor_checks.h"
#include "core/util/cancellation.h"

namespace noctua {
namespace {

// transnet-surf: TransNet output of the target, then the classical SURF pipeline with the
// disparities given (the right images are not needed when disparity is known).
// Adds SURF's detection and matching to `tm`'s matching, its RANSAC to ransac.
StatusOr<std::vector<PoseEstimate>> InferSurf(const PairForward& f, const PairInferenceInputs& in,
                                               const NoctuaConfig& config,
                                               const RansacOptions& ransac, InferTimings* tm) {
  NOCTUA_ASSIGN_OR_RETURN(StereoCamera camera,
                          StereoCamera::Create(in.calibration, config.camera.min_depth,
                                               config.camera.max_depth));
  std::vector<PoseEstimate> out;
  for (int64_t i = 0; i < in.source_left.size(0); ++i) {
    ClassicalStereoFrame s, t;
    s.left = TensorToMat8(f.source_input[i]);
    t.left = TensorToMat8(f.target_input[i]);
    s.right = s.left;  // unused: disparity is given
    t.right = t.left;
    s.disparity = TensorToMatF(in.source_disparity[i]);
    t.disparity = TensorToMatF(in.target_disparity[i]);
    NOCTUA_ASSIGN_OR_RETURN(ClassicalLocalization r,
                            LocalizeClassical(s, t, camera, ClassicalMethod::kSurf,
                                              config.features.classical, ransac));
    tm->matching_ms += r.features_ms + r.matching_ms;
    tm->ransac_ms += r.ransac_ms;
    out.push_back(std::move(static_cast<PoseEstimate&>(r)));  // the diagnostics stay behind
  }
  return out;
}

// bf16 autocast over the networks when asked for and on CUDA; float32 otherwise.
bool NetworksInBf16(const ModelBundle& bundle, const NoctuaConfig& config) {
  return config.inference.Bf16() && bundle.device.is_cuda();
}

// inference.match_weights: RANSAC's weights for the matches of `m` ("scores" keeps the
// paper's). A match without depth at either end keeps weight 0 in every mode.
Status ApplyMatchWeights(const std::string& mode, PairMatches* m) {
  if (mode == "scores") return Status::Ok();
  return CatchTorchErrors("match weights", [&]() -> Status {
    const at::Tensor valid = m->valid.to(at::kBool);
    const at::Tensor w = mode == "zncc" ? (0.5 * (m->matches.zncc + 1.0)).clamp_min(0.0)
                                        : at::ones_like(m->weights);
    m->weights = at::where(valid, w, at::zeros_like(w));
    return Status::Ok();
  });
}

}  // namespace

bool SourceFeaturesReusable(const ModelBundle& bundle) {
  return bundle.featnet && !bundle.colourspace;
}

StatusOr<FeatNetOutput> InferSourceFeatures(ModelBundle& bundle, const at::Tensor& source_left,
                                            const NoctuaConfig& config) {
  if (!SourceFeaturesReusable(bundle)) {
    return FailedPreconditionError(
        fmt::format("{}: source features depend on the target", MethodName(bundle.method)));
  }
  torch::NoGradGuard no_grad;
  bundle.SetTraining(false);
  return CatchTorchErrors("source features", [&]() -> StatusOr<FeatNetOutput> {
    AutocastScope precision(NetworksInBf16(bundle, config));
    FeatNetOutput full = bundle.featnet->forward(source_left.to(bundle.device));
    FeatNetOutput kept;
    kept.keypoints = full.keypoints;
    kept.keypoint_descriptors = full.keypoint_descriptors;
    kept.keypoint_scores = full.keypoint_scores;
    return kept;
  });
}

StatusOr<std::vector<PoseEstimate>> InferPairs(ModelBundle& bundle,
                                                const PairInferenceInputs& in,
                                                const NoctuaConfig& config,
                                                const RansacOptions& ransac,
                                                InferTimings* timings) {
  torch::NoGradGuard no_grad;
  bundle.SetTraining(false);
  const at::Device dev = bundle.device;
  const bool featnet = bundle.info().uses_featnet();
  // Stage boundaries: wait for the device's queued work so that each stage is charged its own.
  auto t = std::chrono::steady_clock::now();
  auto lap = [&](double* ms) {
    if (timings == nullptr) return;
    SynchronizeDevice(dev);
    const auto now = std::chrono::steady_clock::now();
    *ms += std::chrono::duration<double, std::milli>(now - t).count();
    t = now;
  };
  InferTimings unused;
  InferTimings& tm = timings ? *timings : unused;
  NOCTUA_RETURN_IF_ERROR(CheckCancelled("networks"));
  PairForward f;
  {
    AutocastScope precision(NetworksInBf16(bundle, config));
    if (in.source_features != nullptr) {
      if (!featnet || !SourceFeaturesReusable(bundle)) {
        return FailedPreconditionError("source features given to a method that cannot reuse them");
      }
      // The target side of ForwardPair: TransNet (if any), then FeatNet.
      NOCTUA_RETURN_IF_ERROR(CatchTorchErrors("target networks", [&]() -> Status {
        f.target_input = in.target_left.to(dev);
        if (bundle.transnet) {
          f.transformed = bundle.transnet->forward(f.target_input);
          f.target_input = f.transformed;
        }
        f.target = bundle.featnet->forward(f.target_input);
        f.source = *in.source_features;
        return Status::Ok();
      }));
    } else {
      NOCTUA_ASSIGN_OR_RETURN(f, ForwardPair(bundle, in.source_left.to(dev),
                                             in.target_left.to(dev), featnet));
    }
  }
  lap(&tm.networks_ms);
  NOCTUA_RETURN_IF_ERROR(CheckCancelled("matching"));
  if (!featnet) return InferSurf(f, in, config, ransac, &tm);

  NOCTUA_ASSIGN_OR_RETURN(StereoCamera camera,
                          StereoCamera::Create(in.calibration, config.camera.min_depth,
                                               config.camera.max_depth));
  MatcherOptions matcher;
  matcher.temperature = config.train.match_temperature;
  matcher.chunk_pixels = config.models.matcher_chunk_pixels;
  NOCTUA_ASSIGN_OR_RETURN(PairMatches m,
                          MatchPair(f.source, f.target, in.source_disparity.to(dev),
                                    in.target_disparity.to(dev), camera, matcher));
  NOCTUA_RETURN_IF_ERROR(ApplyMatchWeights(config.inference.match_weights, &m));
  lap(&tm.matching_ms);
  NOCTUA_RETURN_IF_ERROR(CheckCancelled("ransac"));
  NOCTUA_ASSIGN_OR_RETURN(std::vector<RansacResult> rs, RansacPoses(m, camera.calibration(), ransac));
  lap(&tm.ransac_ms);
  const at::Tensor sk = m.source_keypoints.detach().to(at::kCPU, at::kDouble).contiguous();
  const at::Tensor tk = m.matches.target_points.detach().to(at::kCPU, at::kDouble).contiguous();
  auto a = sk.accessor<double, 3>();
  auto b = tk.accessor<double, 3>();
  std::vector<PoseEstimate> out;
  for (size_t i = 0; i < rs.size(); ++i) {
    PoseEstimate p;
    p.SetFromRansac(std::move(rs[i]));
    const int64_t idx = static_cast<int64_t>(i);
    for (int64_t j = 0; j < sk.size(1); ++j) {
      p.source_points.emplace_back(a[idx][j][0], a[idx][j][1]);
      p.target_points.emplace_back(b[idx][j][0], b[idx][j][1]);
    }
    out.push_back(std::move(p));
  }
  return out;
}

std::vector<double> TrueMatchErrors(const PoseEstimate& r, const at::Tensor& source_disparity,
                                    const SE3& T_ts, const StereoCamera& camera) {
  std::vector<double> out;
  const at::Tensor d = source_disparity.to(at::kCPU, at::kFloat).contiguous();
  if (d.dim() != 2) return out;
  auto da = d.accessor<float, 2>();
  const int64_t H = d.size(0), W = d.size(1);
  for (size_t j = 0; j < r.source_points.size() && j < r.target_points.size(); ++j) {
    const Eigen::Vector2d& s = r.source_points[j];
    const int64_t u = std::clamp<int64_t>(std::lround(s.x()), 0, W - 1);
    const int64_t v = std::clamp<int64_t>(std::lround(s.y()), 0, H - 1);
    const double disp = da[v][u];
    if (!camera.IsValidDisparity(disp)) continue;
    const Eigen::Vector3d p = T_ts * camera.BackProject(s.x(), s.y(), disp);
    if (!(p.z() > 0)) continue;
    out.push_back((camera.Project(p).head<2>() - r.target_points[j]).norm());
  }
  return out;
}

}  // namespace noctua
