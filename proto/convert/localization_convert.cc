#include "proto/convert/localization_convert.h"

#include <chrono>
#include <cmath>
#include <cstring>

#include <fmt/format.h>

#include "core/data/image_codec.h"
#include "proto/convert/geometry_convert.h"

namespace noctua {
namespace {

std::string Mib(int64_t bytes) { return fmt::format("{:.1f} MiB", bytes / 1048576.0); }

Status CheckDimensions(int width, int height, const LocalizationLimits& limits,
                       std::string_view field) {
  if (width < 1 || height < 1) {
    return InvalidArgumentError(fmt::format("{}: image is empty ({} x {})", field, width, height));
  }
  if (width > limits.max_width || height > limits.max_height) {
    return InvalidArgumentError(fmt::format("{}: {} x {} exceeds the size limit of {} x {}", field,
                                            width, height, limits.max_width, limits.max_height));
  }
  return Status::Ok();
}

Status CheckMultiple(const Image& image, int multiple, std::string_view field) {
  if (multiple > 1 && (image.width() % multiple != 0 || image.height() % multiple != 0)) {
    return InvalidArgumentError(
        fmt::format("{}: {} x {} is not a multiple of {} in both width and height (the model "
                    "needs it)",
                    field, image.width(), image.height(), multiple));
  }
  return Status::Ok();
}

StatusOr<Image> DecodeEncoded(std::string_view bytes, const LocalizationLimits& limits,
                              std::string_view field) {
  if (bytes.empty()) return InvalidArgumentError(fmt::format("{}: image is empty (0 bytes)", field));
  if (static_cast<int64_t>(bytes.size()) > limits.max_image_bytes) {
    return InvalidArgumentError(fmt::format("{}: {} bytes exceed the limit of {} per image", field,
                                            bytes.size(), Mib(limits.max_image_bytes)));
  }
  NOCTUA_ASSIGN_OR_RETURN(const ImageHeaderSize size, PeekImageSize(bytes, field));
  NOCTUA_RETURN_IF_ERROR(CheckDimensions(size.width, size.height, limits, field));
  StatusOr<Image> image = DecodeImage(bytes);
  // PeekImageSize accepted it: PNG or JPEG.
  const char* kind = DetectImageFormat(bytes).value() == ImageFormat::kPng ? "PNG" : "JPEG";
  if (!image.ok()) {
    const Status& s = image.status();
    if (s.code() == StatusCode::kUnimplemented) {
      return InvalidArgumentError(fmt::format("{}: unsupported {}: {}", field, kind, s.message()));
    }
    return InvalidArgumentError(fmt::format("{}: corrupt {}: {}", field, kind, s.message()));
  }
  if (image->width() != size.width || image->height() != size.height) {
    return InvalidArgumentError(fmt::format("{}: corrupt {}: header says {} x {}, decoded {} x {}",
                                            field, kind, size.width, size.height,
                                            image->width(), image->height()));
  }
  return image;
}

StatusOr<Image> DecodeRaw(const v1::RawImage& raw, const LocalizationLimits& limits,
                          std::string_view field) {
  if (raw.channels() != 1 && raw.channels() != 3) {
    return InvalidArgumentError(
        fmt::format("{}.raw.channels: must be 1 (grey) or 3 (RGB), got {}", field, raw.channels()));
  }
  NOCTUA_RETURN_IF_ERROR(CheckDimensions(raw.width(), raw.height(), limits,
                                         fmt::format("{}.raw", field)));
  const int64_t expected = int64_t{raw.width()} * raw.height() * raw.channels();
  if (expected > limits.max_image_bytes) {
    return InvalidArgumentError(fmt::format("{}.raw: {} bytes exceed the limit of {} per image",
                                            field, expected, Mib(limits.max_image_bytes)));
  }
  if (static_cast<int64_t>(raw.pixels().size()) != expected) {
    return InvalidArgumentError(fmt::format(
        "{}.raw.pixels: {} bytes, expected width * height * channels = {} x {} x {} = {}", field,
        raw.pixels().size(), raw.width(), raw.height(), raw.channels(), expected));
  }
  StatusOr<Image> image = Image::Create(raw.width(), raw.height(), raw.channels());
  if (!image.ok()) return image.status().WithContext(fmt::format("{}.raw", field));
  std::memcpy(image->data(), raw.pixels().data(), static_cast<size_t>(expected));
  return image;
}

double MillisecondsSince(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
      .count();
}

}  // namespace

Status LocalizationLimits::Validate() const {
  if (max_width < 1 || max_width > kMaxImageDimension) {
    return InvalidArgumentError(
        fmt::format("max_width: must be in [1, {}] (got {})", kMaxImageDimension, max_width));
  }
  if (max_height < 1 || max_height > kMaxImageDimension) {
    return InvalidArgumentError(
        fmt::format("max_height: must be in [1, {}] (got {})", kMaxImageDimension, max_height));
  }
  // Four images must fit a gRPC message (< 2 GiB) with room to spare.
  if (max_image_bytes < 1024 || max_image_bytes > (int64_t{256} << 20)) {
    return InvalidArgumentError(fmt::format(
        "max_image_bytes: must be in [1 KiB, 256 MiB] (got {})", max_image_bytes));
  }
  if (size_multiple < 1) {
    return InvalidArgumentError(fmt::format("size_multiple: must be >= 1 (got {})", size_multiple));
  }
  if (max_ransac_iterations < 1) {
    return InvalidArgumentError(
        fmt::format("max_ransac_iterations: must be >= 1 (got {})", max_ransac_iterations));
  }
  if (max_refit_rounds < 1) {
    return InvalidArgumentError(
        fmt::format("max_refit_rounds: must be >= 1 (got {})", max_refit_rounds));
  }
  return Status::Ok();
}

int64_t LocalizationLimits::MaxMessageBytes() const { return 4 * max_image_bytes + (1 << 20); }

StatusOr<ImageHeaderSize> PeekImageSize(std::string_view bytes, std::string_view field) {
  StatusOr<ImageHeaderSize> size = PeekImageSize(bytes);
  if (!size.ok()) {
    return InvalidArgumentError(fmt::format("{}: {}", field, size.status().message()));
  }
  return size;
}

StatusOr<Image> DecodeImageProto(const v1::Image& msg, const LocalizationLimits& limits,
                                 std::string_view field) {
  switch (msg.data_case()) {
    case v1::Image::kEncoded:
      return DecodeEncoded(msg.encoded(), limits, field);
    case v1::Image::kRaw:
      return DecodeRaw(msg.raw(), limits, field);
    case v1::Image::DATA_NOT_SET:
      break;
  }
  return InvalidArgumentError(
      fmt::format("{}: image is empty (neither encoded bytes nor raw pixels)", field));
}

StatusOr<StereoFrame> DecodeStereoPair(const v1::StereoPair& msg, const LocalizationLimits& limits,
                                       std::string_view field) {
  StereoFrame frame;
  const std::string left_field = fmt::format("{}.left", field);
  const std::string right_field = fmt::format("{}.right", field);
  if (!msg.has_left()) return InvalidArgumentError(fmt::format("{}: required", left_field));
  if (!msg.has_right()) return InvalidArgumentError(fmt::format("{}: required", right_field));
  NOCTUA_ASSIGN_OR_RETURN(frame.left, DecodeImageProto(msg.left(), limits, left_field));
  NOCTUA_ASSIGN_OR_RETURN(frame.right, DecodeImageProto(msg.right(), limits, right_field));
  if (frame.left.width() != frame.right.width() || frame.left.height() != frame.right.height()) {
    return InvalidArgumentError(fmt::format("{}: {} x {} differs from {}'s {} x {}", right_field,
                                            frame.right.width(), frame.right.height(), left_field,
                                            frame.left.width(), frame.left.height()));
  }
  NOCTUA_RETURN_IF_ERROR(CheckMultiple(frame.left, limits.size_multiple, left_field));
  if (frame.left.channels() != frame.right.channels()) {
    frame.left = ToRgb(frame.left);
    frame.right = ToRgb(frame.right);
  }
  if (!msg.has_calibration()) {
    return InvalidArgumentError(fmt::format("{}.calibration: required", field));
  }
  NOCTUA_ASSIGN_OR_RETURN(frame.calibration,
                          FromProto(msg.calibration(), fmt::format("{}.calibration", field)));
  return frame;
}

StatusOr<RansacOptions> DecodeRansacOptions(const v1::RansacOptions& msg,
                                            const RansacOptions& defaults,
                                            const LocalizationLimits& limits) {
  RansacOptions o = defaults;
  if (msg.has_iterations()) o.iterations = msg.iterations().value();
  if (msg.has_sample_size()) o.sample_size = msg.sample_size().value();
  if (msg.has_inlier_threshold()) o.inlier_threshold = msg.inlier_threshold().value();
  if (msg.has_early_exit_ratio()) o.early_exit_ratio = msg.early_exit_ratio().value();
  if (msg.has_min_inliers()) o.min_inliers = msg.min_inliers().value();
  if (msg.has_adaptive()) o.adaptive = msg.adaptive().value();
  if (msg.has_confidence()) o.confidence = msg.confidence().value();
  if (msg.has_max_iterations()) o.max_iterations = msg.max_iterations().value();
  if (msg.has_local_refinement()) o.local_refinement = msg.local_refinement().value();
  if (msg.has_refit_rounds()) o.refit_rounds = msg.refit_rounds().value();
  if (msg.has_seed()) o.seed = msg.seed().value();
  if (msg.has_inlier_metric()) o.inlier_metric = msg.inlier_metric().value();
  if (msg.has_inlier_threshold_px()) o.inlier_threshold_px = msg.inlier_threshold_px().value();
  if (msg.has_refine_reprojection()) o.refine_reprojection = msg.refine_reprojection().value();
  if (msg.has_max_translation_sigma()) {
    o.max_translation_sigma = msg.max_translation_sigma().value();
  }
  // An iteration count without the adaptive cap raised with it would fail validation with a
  // message about max_iterations the caller never sent: raise the cap along.
  if (msg.has_iterations() && !msg.has_max_iterations() && o.max_iterations < o.iterations) {
    o.max_iterations = o.iterations;
  }
  NOCTUA_RETURN_IF_ERROR(o.Validate());
  if (o.iterations > limits.max_ransac_iterations) {
    return InvalidArgumentError(fmt::format("ransac.iterations: must be <= {} on this server (got {})",
                                            limits.max_ransac_iterations, o.iterations));
  }
  if (o.max_iterations > limits.max_ransac_iterations) {
    return InvalidArgumentError(
        fmt::format("ransac.max_iterations: must be <= {} on this server (got {})",
                    limits.max_ransac_iterations, o.max_iterations));
  }
  if (o.refit_rounds > limits.max_refit_rounds) {
    return InvalidArgumentError(
        fmt::format("ransac.refit_rounds: must be <= {} on this server (got {})",
                    limits.max_refit_rounds, o.refit_rounds));
  }
  return o;
}

Status CheckSameSize(int source_width, int source_height, int target_width, int target_height,
                     std::string_view source_field) {
  if (source_width != target_width || source_height != target_height) {
    return InvalidArgumentError(fmt::format("target: {} x {} differs from {}'s {} x {}",
                                            target_width, target_height, source_field,
                                            source_width, source_height));
  }
  return Status::Ok();
}

Status CheckKeyframeIdSyntax(std::string_view id, std::string_view field) {
  bool ok = id.size() == 35 && id.substr(0, 3) == "kf-";
  for (size_t i = 3; ok && i < id.size(); ++i) {
    const char c = id[i];
    ok = (c >= '0' && c <= '9') || (c >= 'a' && c <= 'f');
  }
  if (!ok) {
    // Echo at most a short, printable prefix of what was sent.
    std::string shown;
    for (char c : id.substr(0, 40)) shown += (c >= 32 && c < 127) ? c : '?';
    return InvalidArgumentError(fmt::format(
        "{}: '{}' is not a keyframe id (expected 'kf-' and 32 hex digits, as RegisterKeyframe "
        "returns)",
        field, shown));
  }
  return Status::Ok();
}

StatusOr<DecodedLocalizeRequest> DecodeLocalizeRequest(const v1::LocalizePairRequest& msg,
                                                       const LocalizationLimits& limits,
                                                       const RansacOptions& ransac_defaults) {
  const auto start = std::chrono::steady_clock::now();
  DecodedLocalizeRequest out;
  switch (msg.source_kind_case()) {
    case v1::LocalizePairRequest::kSource: {
      NOCTUA_ASSIGN_OR_RETURN(StereoFrame source, DecodeStereoPair(msg.source(), limits, "source"));
      out.source = std::move(source);
      break;
    }
    case v1::LocalizePairRequest::kSourceKeyframeId:
      NOCTUA_RETURN_IF_ERROR(CheckKeyframeIdSyntax(msg.source_keyframe_id(), "source_keyframe_id"));
      out.source_keyframe_id = msg.source_keyframe_id();
      break;
    case v1::LocalizePairRequest::SOURCE_KIND_NOT_SET:
      return InvalidArgumentError(
          "source: required (a stereo pair, or source_keyframe_id from RegisterKeyframe)");
  }
  if (!msg.has_target()) return InvalidArgumentError("target: required");
  NOCTUA_ASSIGN_OR_RETURN(out.target, DecodeStereoPair(msg.target(), limits, "target"));
  if (out.source) {
    NOCTUA_RETURN_IF_ERROR(CheckSameSize(out.source->left.width(), out.source->left.height(),
                                         out.target.left.width(), out.target.left.height(),
                                         "source"));
  }
  NOCTUA_ASSIGN_OR_RETURN(out.ransac, DecodeRansacOptions(msg.ransac(), ransac_defaults, limits));
  out.method = msg.method();
  out.model_version = msg.model_version();
  out.include_matches = msg.include_matches();
  out.decode_ms = MillisecondsSince(start);
  return out;
}

v1::Outcome ToProto(RansacOutcome outcome) {
  switch (outcome) {
    case RansacOutcome::kSuccess:
      return v1::OUTCOME_LOCALIZED;
    case RansacOutcome::kTooFewPoints:
      return v1::OUTCOME_TOO_FEW_POINTS;
    case RansacOutcome::kDegenerate:
      return v1::OUTCOME_DEGENERATE;
    case RansacOutcome::kTooFewInliers:
      return v1::OUTCOME_TOO_FEW_INLIERS;
    case RansacOutcome::kPoorlyConstrained:
      return v1::OUTCOME_POORLY_CONSTRAINED;
  }
  return v1::OUTCOME_UNSPECIFIED;
}

StatusOr<RansacOutcome> FromProto(v1::Outcome outcome, std::string_view field) {
  switch (outcome) {
    case v1::OUTCOME_LOCALIZED:
      return RansacOutcome::kSuccess;
    case v1::OUTCOME_TOO_FEW_POINTS:
      return RansacOutcome::kTooFewPoints;
    case v1::OUTCOME_DEGENERATE:
      return RansacOutcome::kDegenerate;
    case v1::OUTCOME_TOO_FEW_INLIERS:
      return RansacOutcome::kTooFewInliers;
    case v1::OUTCOME_POORLY_CONSTRAINED:
      return RansacOutcome::kPoorlyConstrained;
    default:
      break;
  }
  return InvalidArgumentError(
      fmt::format("{}: unknown outcome {}", field, static_cast<int>(outcome)));
}

void ToProto(const StageTimings& t, double queue_ms, v1::StageTimings* msg) {
  msg->set_queue_ms(queue_ms);
  msg->set_decode_ms(t.decode_ms);
  msg->set_disparity_ms(t.disparity_ms);
  msg->set_networks_ms(t.networks_ms);
  msg->set_matching_ms(t.matching_ms);
  msg->set_ransac_ms(t.ransac_ms);
  msg->set_total_ms(queue_ms + t.total_ms());
}

StageTimings FromProto(const v1::StageTimings& msg) {
  StageTimings t;
  t.decode_ms = msg.decode_ms();
  t.disparity_ms = msg.disparity_ms();
  t.networks_ms = msg.networks_ms();
  t.matching_ms = msg.matching_ms();
  t.ransac_ms = msg.ransac_ms();
  return t;
}

void ToProto(const VehicleRelativePose& pose, v1::PlanarPose* msg) {
  const Eigen::Matrix3d& R = pose.se3().rotation();
  msg->set_x(pose.se3().translation().x());
  msg->set_y(pose.se3().translation().y());
  msg->set_yaw(std::atan2(R(1, 0), R(0, 0)));
}

void EncodeLocalizeResponse(const LocalizationResult& result, const StageTimings& timings,
                            double queue_ms, bool source_cached, bool include_matches,
                            const CameraMounting& mounting, v1::LocalizePairResponse* msg) {
  msg->set_outcome(ToProto(result.outcome));
  msg->set_outcome_name(std::string(RansacOutcomeName(result.outcome)));
  ToProto(result.T_target_source.se3(), msg->mutable_t_target_source());
  ToProto(mounting.ToVehicle(result.T_target_source), msg->mutable_vehicle());
  msg->set_inliers(result.inliers);
  msg->set_candidates(result.candidates);
  msg->set_inlier_ratio(result.inlier_ratio());
  msg->set_translation_sigma(result.translation_sigma);
  ToProto(timings, queue_ms, msg->mutable_timings());
  msg->set_method(result.method);
  msg->set_model_version(result.model_version);
  msg->set_source_cached(source_cached);
  msg->clear_matches();
  if (include_matches) {
    const size_t n = std::min(result.source_points.size(), result.target_points.size());
    for (size_t i = 0; i < n; ++i) {
      v1::Match* m = msg->add_matches();
      m->set_source_u(result.source_points[i].x());
      m->set_source_v(result.source_points[i].y());
      m->set_target_u(result.target_points[i].x());
      m->set_target_v(result.target_points[i].y());
      m->set_inlier(i < result.inlier_mask.size() && result.inlier_mask[i] != 0);
    }
  }
}

StatusOr<LocalizationResult> DecodeLocalizeResponse(const v1::LocalizePairResponse& msg) {
  LocalizationResult r;
  NOCTUA_ASSIGN_OR_RETURN(r.outcome, FromProto(msg.outcome(), "outcome"));
  NOCTUA_ASSIGN_OR_RETURN(SE3 T, FromProto(msg.t_target_source(), "T_target_source"));
  r.T_target_source = RelativePose(T);
  r.inliers = msg.inliers();
  r.translation_sigma = msg.translation_sigma();
  r.candidates = msg.candidates();
  if (r.inliers < 0 || r.candidates < 0 || r.inliers > r.candidates) {
    return InvalidArgumentError(fmt::format("inliers: {} of {} candidates is not a count",
                                            r.inliers, r.candidates));
  }
  r.timings = FromProto(msg.timings());
  r.method = msg.method();
  r.model_version = msg.model_version();
  for (const v1::Match& m : msg.matches()) {
    r.source_points.emplace_back(m.source_u(), m.source_v());
    r.target_points.emplace_back(m.target_u(), m.target_v());
    r.inlier_mask.push_back(m.inlier() ? 1 : 0);
  }
  return r;
}

namespace {
void EncodeImageRaw(const Image& image, v1::Image* msg) {
  v1::RawImage* raw = msg->mutable_raw();
  raw->set_width(image.width());
  raw->set_height(image.height());
  raw->set_channels(image.channels());
  raw->set_pixels(reinterpret_cast<const char*>(image.data()), image.size_bytes());
}
}  // namespace

void EncodeStereoPairRaw(const StereoFrame& frame, v1::StereoPair* msg) {
  EncodeImageRaw(frame.left, msg->mutable_left());
  EncodeImageRaw(frame.right, msg->mutable_right());
  ToProto(frame.calibration, msg->mutable_calibration());
}

void EncodeRansacOptions(const RansacOptions& o, v1::RansacOptions* msg) {
  msg->mutable_iterations()->set_value(o.iterations);
  msg->mutable_sample_size()->set_value(o.sample_size);
  msg->mutable_inlier_threshold()->set_value(o.inlier_threshold);
  msg->mutable_early_exit_ratio()->set_value(o.early_exit_ratio);
  msg->mutable_min_inliers()->set_value(o.min_inliers);
  msg->mutable_adaptive()->set_value(o.adaptive);
  msg->mutable_confidence()->set_value(o.confidence);
  msg->mutable_max_iterations()->set_value(o.max_iterations);
  msg->mutable_local_refinement()->set_value(o.local_refinement);
  msg->mutable_refit_rounds()->set_value(o.refit_rounds);
  msg->mutable_seed()->set_value(o.seed);
  msg->mutable_inlier_metric()->set_value(o.inlier_metric);
  msg->mutable_inlier_threshold_px()->set_value(o.inlier_threshold_px);
  msg->mutable_refine_reprojection()->set_value(o.refine_reprojection);
  msg->mutable_max_translation_sigma()->set_value(o.max_translation_sigma);
}

}  // namespace noctua
