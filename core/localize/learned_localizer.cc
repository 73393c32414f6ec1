#include "core/localize/learned_localizer.h"

#include <algorithm>
#include <chrono>
#include <cstring>
#include <mutex>

#include <ATen/ATen.h>
#include <fmt/format.h>

#include "core/config/config.h"
#include "core/data/disparity.h"
#include "core/data/sha256.h"
#include "core/inference/model_bundle.h"
#include "core/inference/pair_inference.h"
#include "core/models/block_matching.h"
#include "core/models/device_name.h"
#include "core/models/device_sync.h"
#include "core/models/method_registry.h"
#include "core/models/tensor_checks.h"
#include "core/util/cancellation.h"
#include "core/util/files.h"

namespace noctua {
namespace {

double MsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

// (1, 3, H, W) float RGB in [0, 1]; grey images are repeated to three channels.
at::Tensor ImageTensor(const Image& image) {
  const Image rgb = image.channels() == 3 ? image : ToRgb(image);
  at::Tensor t = at::empty({rgb.height(), rgb.width(), 3}, at::kByte);
  std::memcpy(t.data_ptr(), rgb.data(), rgb.size_bytes());
  return t.permute({2, 0, 1}).unsqueeze(0).to(at::kFloat).div_(255.0).contiguous();
}

bool SameCalibration(const StereoCalibration& a, const StereoCalibration& b) {
  return a.fu == b.fu && a.fv == b.fv && a.cu == b.cu && a.cv == b.cv && a.baseline == b.baseline;
}

class LearnedFrame final : public PreparedFrame {
 public:
  LearnedFrame(const Localizer* owner, FrameRole role, int w, int h)
      : owner_(owner), role_(role), width_(w), height_(h) {}
  FrameRole role() const override { return role_; }
  int width() const override { return width_; }
  int height() const override { return height_; }
  size_t memory_bytes() const override {
    auto bytes = [](const at::Tensor& t) {
      return t.defined() ? static_cast<size_t>(t.numel()) * t.element_size() : size_t{0};
    };
    return bytes(image) + bytes(disparity) + bytes(features.keypoints) +
           bytes(features.keypoint_descriptors) + bytes(features.keypoint_scores);
  }
  const Localizer* owner() const { return owner_; }
  StageTimings& mutable_timings() { return timings_; }

  at::Tensor image;      // (1, 3, H, W), on the model's device
  at::Tensor disparity;  // (1, H, W), on the model's device
  StereoCalibration calibration;
  // A source frame's keypoints, descriptors and scores (InferSourceFeatures), when the method
  // can reuse them; undefined tensors otherwise.
  FeatNetOutput features;
  bool has_features() const { return features.keypoints.defined(); }

 private:
  const Localizer* owner_;
  FrameRole role_;
  int width_, height_;
};

class LearnedLocalizerImpl final : public Localizer {
 public:
  LearnedLocalizerImpl(ModelBundle bundle, const NoctuaConfig& config, std::string version)
      : bundle_(std::move(bundle)), config_(config), version_(std::move(version)) {
    bm_.min_disparity = config.data.sgbm.min_disparity;
    bm_.num_disparities = config.data.sgbm.num_disparities;
    bm_.min_value = config.data.sgbm.min_value;
    bm_.block_size = config.inference.block_size;
    bm_.uniqueness_ratio = config.inference.uniqueness_ratio;
    bm_.lr_max_diff = config.inference.lr_max_diff;
    bm_.check_finite = false;  // grey levels of 8-bit images are always finite
  }

  std::string_view method() const override { return MethodName(bundle_.method); }
  const std::string& model_version() const override { return version_; }
  int size_multiple() const override { return 16; }

  StatusOr<std::shared_ptr<const PreparedFrame>> Prepare(const StereoFrame& frame,
                                                         FrameRole role) const override {
    const char* field = role == FrameRole::kSource ? "source" : "target";
    NOCTUA_RETURN_IF_ERROR(ValidateStereoFrame(frame, size_multiple(), field));
    auto out = std::make_shared<LearnedFrame>(this, role, frame.left.width(), frame.left.height());
    NOCTUA_RETURN_IF_ERROR(CheckCancelled("disparity"));
    auto t0 = std::chrono::steady_clock::now();
    NOCTUA_ASSIGN_OR_RETURN(out->disparity, FrameDisparity(frame));
    out->mutable_timings().disparity_ms = MsSince(t0);
    NOCTUA_RETURN_IF_ERROR(CheckCancelled("networks"));
    out->calibration = frame.calibration;
    NOCTUA_RETURN_IF_ERROR(CatchTorchErrors("frame upload", [&]() -> Status {
      out->image = ImageTensor(frame.left).to(bundle_.device);
      return Status::Ok();
    }));
    if (role == FrameRole::kSource && config_.inference.cache_source_features &&
        SourceFeaturesReusable(bundle_)) {
      t0 = std::chrono::steady_clock::now();
      std::lock_guard<std::mutex> lock(mu_);
      NOCTUA_ASSIGN_OR_RETURN(out->features, InferSourceFeatures(bundle_, out->image, config_));
      Synchronize();
      out->mutable_timings().networks_ms = MsSince(t0);
    }
    return std::shared_ptr<const PreparedFrame>(std::move(out));
  }

  StatusOr<LocalizationResult> Match(const PreparedFrame& source, const PreparedFrame& target,
                                     const RansacOptions& ransac) const override {
    NOCTUA_ASSIGN_OR_RETURN(FramePair pair, CheckPair(source, target));
    return std::move(RunBatch({pair}, ransac).at(0));
  }

  std::vector<StatusOr<LocalizationResult>> MatchBatch(const std::vector<PairRef>& pairs,
                                                       const RansacOptions& ransac) const override {
    std::vector<StatusOr<LocalizationResult>> out(pairs.size(), InternalError("not matched"));
    // Pairs of one size, calibration and kind of source (with or without kept features) share
    // a batch; the groups keep the callers' order.
    std::vector<std::vector<size_t>> groups;
    std::vector<FramePair> checked(pairs.size());
    for (size_t i = 0; i < pairs.size(); ++i) {
      if (pairs[i].source == nullptr || pairs[i].target == nullptr) {
        out[i] = InvalidArgumentError("MatchBatch: a pair without its frames");
        continue;
      }
      StatusOr<FramePair> p = CheckPair(*pairs[i].source, *pairs[i].target);
      if (!p.ok()) {
        out[i] = p.status();
        continue;
      }
      checked[i] = *p;
      auto same = [&](size_t j) {
        const LearnedFrame& a = *checked[j].source;
        const LearnedFrame& b = *p->source;
        return a.width() == b.width() && a.height() == b.height() &&
               SameCalibration(a.calibration, b.calibration) &&
               a.has_features() == b.has_features();
      };
      auto g = std::find_if(groups.begin(), groups.end(),
                            [&](const std::vector<size_t>& group) { return same(group[0]); });
      if (g == groups.end()) {
        groups.push_back({i});
      } else {
        g->push_back(i);
      }
    }
    for (const std::vector<size_t>& group : groups) {
      std::vector<FramePair> batch;
      for (size_t i : group) batch.push_back(checked[i]);
      std::vector<StatusOr<LocalizationResult>> r = RunBatch(batch, ransac);
      for (size_t k = 0; k < group.size(); ++k) out[group[k]] = std::move(r[k]);
    }
    return out;
  }

 private:
  struct FramePair {
    const LearnedFrame* source = nullptr;
    const LearnedFrame* target = nullptr;
  };

  // The frames of one pair as this localizer prepared them, or why they cannot be matched.
  StatusOr<FramePair> CheckPair(const PreparedFrame& source, const PreparedFrame& target) const {
    const auto* s = dynamic_cast<const LearnedFrame*>(&source);
    const auto* t = dynamic_cast<const LearnedFrame*>(&target);
    if (!s || !t || s->owner() != this || t->owner() != this) {
      return InvalidArgumentError(
          fmt::format("{}: frames were prepared by another localizer", method()));
    }
    if (s->role() != FrameRole::kSource || t->role() != FrameRole::kTarget) {
      return InvalidArgumentError("frames passed with the wrong roles (source, target)");
    }
    if (s->width() != t->width() || s->height() != t->height()) {
      return InvalidArgumentError(fmt::format("source is {} x {} but target is {} x {}",
                                              s->width(), s->height(), t->width(), t->height()));
    }
    if (!SameCalibration(s->calibration, t->calibration)) {
      return InvalidArgumentError("source and target calibrations differ (one camera expected)");
    }
    return FramePair{s, t};
  }

  // Checked pairs of one size and calibration whose sources all keep features or all do not:
  // one InferPairs over the stacked images. Element k answers pairs[k]; an error of the batch
  // is every pair's.
  std::vector<StatusOr<LocalizationResult>> RunBatch(const std::vector<FramePair>& pairs,
                                                     const RansacOptions& ransac) const {
    std::vector<StatusOr<LocalizationResult>> out;
    auto fail = [&](const Status& s) {
      out.assign(pairs.size(), s);
      return std::move(out);
    };
    const LearnedFrame& first = *pairs.at(0).source;
    PairInferenceInputs in;
    in.calibration = first.calibration;
    FeatNetOutput features;
    Status stacked = CatchTorchErrors("batch", [&]() -> Status {
      auto cat = [&](auto member) {
        std::vector<at::Tensor> parts;
        for (const FramePair& p : pairs) parts.push_back(member(p));
        return parts.size() == 1 ? parts[0] : at::cat(parts, 0);
      };
      in.source_left = cat([](const FramePair& p) { return p.source->image; });
      in.target_left = cat([](const FramePair& p) { return p.target->image; });
      in.source_disparity = cat([](const FramePair& p) { return p.source->disparity; });
      in.target_disparity = cat([](const FramePair& p) { return p.target->disparity; });
      if (first.has_features()) {
        features.keypoints = cat([](const FramePair& p) { return p.source->features.keypoints; });
        features.keypoint_descriptors =
            cat([](const FramePair& p) { return p.source->features.keypoint_descriptors; });
        features.keypoint_scores =
            cat([](const FramePair& p) { return p.source->features.keypoint_scores; });
        in.source_features = &features;
      }
      return Status::Ok();
    });
    if (!stacked.ok()) return fail(stacked);
    std::vector<PoseEstimate> r;
    InferTimings stages;
    {
      std::lock_guard<std::mutex> lock(mu_);
      StatusOr<std::vector<PoseEstimate>> inferred =
          InferPairs(bundle_, in, config_, ransac, &stages);
      if (!inferred.ok()) return fail(inferred.status());
      r = std::move(*inferred);
    }
    if (r.size() != pairs.size()) {
      return fail(InternalError(fmt::format("InferPairs answered {} of {} pairs", r.size(),
                                            pairs.size())));
    }
    for (size_t k = 0; k < pairs.size(); ++k) {
      LocalizationResult result;
      result.method = std::string(method());
      result.model_version = version_;
      result.timings += pairs[k].source->timings();
      result.timings += pairs[k].target->timings();
      result.timings.networks_ms += stages.networks_ms;
      result.timings.matching_ms += stages.matching_ms;
      result.timings.ransac_ms += stages.ransac_ms;
      static_cast<PoseEstimate&>(result) = std::move(r[k]);
      out.push_back(std::move(result));
    }
    return out;
  }

  // (1, H, W) disparity of the frame's left image on the model's device: OpenCV SGBM on the
  // CPU, or block matching in tensor ops on the device (config.inference.disparity).
  StatusOr<at::Tensor> FrameDisparity(const StereoFrame& frame) const {
    if (config_.inference.BlockMatching()) {
      return CatchTorchErrors("disparity", [&]() -> StatusOr<at::Tensor> {
        auto grey = [&](const Image& im) {
          const Image g = im.channels() == 1 ? im : ToGrey(im);
          at::Tensor t = at::empty({1, 1, g.height(), g.width()}, at::kByte);
          std::memcpy(t.data_ptr(), g.data(), g.size_bytes());
          return t.to(bundle_.device).to(at::kFloat);
        };
        NOCTUA_ASSIGN_OR_RETURN(at::Tensor d,
                                BlockMatchDisparity(grey(frame.left), grey(frame.right), bm_));
        Synchronize();
        return d;
      });
    }
    NOCTUA_ASSIGN_OR_RETURN(FloatImage d,
                            ComputeDisparity(frame.left, frame.right, config_.data.sgbm));
    return CatchTorchErrors("disparity", [&]() -> StatusOr<at::Tensor> {
      at::Tensor t = at::empty({1, d.height(), d.width()}, at::kFloat);
      std::memcpy(t.data_ptr(), d.data(), d.size() * sizeof(float));
      return t.to(bundle_.device);
    });
  }

  // Waits for the device so that stage timings charge each stage its own work.
  void Synchronize() const { SynchronizeDevice(bundle_.device); }

  mutable std::mutex mu_;            // serialises network runs on the bundle
  mutable ModelBundle bundle_;
  NoctuaConfig config_;
  BlockMatchingOptions bm_;
  std::string version_;
};

}  // namespace

StatusOr<std::unique_ptr<Localizer>> CreateLearnedLocalizer(const LocalizerSpec& spec,
                                                            const NoctuaConfig& config) {
  NOCTUA_ASSIGN_OR_RETURN(Method method, ParseMethod(spec.method));
  NOCTUA_ASSIGN_OR_RETURN(std::string bytes, ReadFileToString(spec.checkpoint));
  NOCTUA_ASSIGN_OR_RETURN(Checkpoint ck, ParseCheckpoint(bytes, spec.checkpoint));
  if (ck.meta.method != MethodName(method)) {
    return InvalidArgumentError(fmt::format("--checkpoint {}: a {} checkpoint, not {}",
                                            spec.checkpoint, ck.meta.method, spec.method));
  }
  NOCTUA_ASSIGN_OR_RETURN(const at::Device device, ParseDevice(spec.device));
  StatusOr<NoctuaConfig> trained = ConfigForCheckpoint(ck, config);
  if (!trained.ok()) return trained.status().WithContext(spec.checkpoint);
  const NoctuaConfig& model_config = *trained;
  NOCTUA_ASSIGN_OR_RETURN(
      ModelBundle bundle,
      CreateModelBundle(method, model_config, device, /*for_training=*/false, 0));
  NOCTUA_RETURN_IF_ERROR(LoadBundle(ck, &bundle).WithContext(spec.checkpoint));
  const std::string version =
      fmt::format("{}@{}", MethodName(method), Sha256Hex(bytes).substr(0, 12));
  return std::unique_ptr<Localizer>(
      std::make_unique<LearnedLocalizerImpl>(std::move(bundle), model_config, version));
}

}  // namespace noctua
