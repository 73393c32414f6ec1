#include "client/localize_command.h"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>
#include <optional>
#include <thread>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "client/remote_localizer.h"
#include "client/rpc_flags.h"
#include "core/data/utias_layout.h"
#include "core/util/files.h"
#include "core/util/json_fields.h"
#include "proto/convert/geometry_convert.h"
#include "proto/convert/status_convert.h"

namespace noctua {
namespace {

constexpr const char* kCommand = "noctua localize";

struct LocalizeFlags {
  LocalizeFiles files;
  std::string calib_file;
  std::optional<double> fu, fv, cu, cv, baseline;
  std::string method;
  std::string checkpoint;
  std::string device = "cpu";
  RpcFlags rpc;
  bool json = false;
};

StatusOr<StereoCalibration> CalibrationFromFlags(const LocalizeFlags& f) {
  const bool any_value = f.fu || f.fv || f.cu || f.cv || f.baseline;
  if (!f.calib_file.empty()) {
    if (any_value) {
      return InvalidArgumentError("--calib: give either --calib or --fu/--fv/--cu/--cv/--baseline");
    }
    NOCTUA_ASSIGN_OR_RETURN(std::string text, ReadFileToString(f.calib_file));
    // The dataset's calibration.json (core/data/utias_layout.h): fu, fv, cu, cv, baseline; its
    // width, height and T_sv are accepted and not used here.
    DatasetCalibration calib;
    NOCTUA_RETURN_IF_ERROR(ReadJsonFields(text, f.calib_file, &calib));
    NOCTUA_RETURN_IF_ERROR(calib.stereo.Validate().WithContext(f.calib_file));
    return calib.stereo;
  }
  if (!(f.fu && f.fv && f.cu && f.cv && f.baseline)) {
    return InvalidArgumentError(
        "--calib FILE or all of --fu, --fv, --cu, --cv, --baseline: the calibration is required");
  }
  StereoCalibration c;
  c.fu = *f.fu;
  c.fv = *f.fv;
  c.cu = *f.cu;
  c.cv = *f.cv;
  c.baseline = *f.baseline;
  Status s = c.Validate();
  if (!s.ok()) {
    // "calibration.fu: ..." -> "--fu: ..."
    std::string msg = s.message();
    if (msg.rfind("calibration.", 0) == 0) msg = "--" + msg.substr(12);
    return InvalidArgumentError(msg);
  }
  return c;
}

nlohmann::json NumberArray(const google::protobuf::RepeatedField<double>& values) {
  nlohmann::json a = nlohmann::json::array();
  for (double v : values) a.push_back(v);
  return a;
}

int Run(const CommonFlags& common, const LocalizeFlags& flags) {
  StatusOr<NoctuaConfig> config = SetUpProcess(common, "noctua");
  if (!config.ok()) return ReportFatal(kCommand, config.status());
  StatusOr<StereoCalibration> calibration = CalibrationFromFlags(flags);
  if (!calibration.ok()) return ReportFatal(kCommand, calibration.status());
  if (flags.rpc.server.empty() && flags.method.empty()) {
    return ReportFatal(kCommand, InvalidArgumentError("--method: required without --server"));
  }
  StatusOr<v1::LocalizePairRequest> request =
      BuildLocalizeRequest(flags.files, *calibration, flags.method, config->ransac);
  if (!request.ok()) return ReportFatal(kCommand, request.status());

  v1::LocalizePairResponse response;
  if (flags.rpc.server.empty()) {
    StatusOr<CameraMounting> mounting = config->camera.Mounting();
    if (!mounting.ok()) return ReportFatal(kCommand, mounting.status());
    LocalizerSpec spec;
    spec.method = flags.method;
    spec.checkpoint = flags.checkpoint;
    spec.device = flags.device;
    StatusOr<std::unique_ptr<Localizer>> localizer = CreateLocalizer(spec, *config);
    if (!localizer.ok()) return ReportFatal(kCommand, localizer.status());
    StatusOr<v1::LocalizePairResponse> local = LocalizeRequestLocally(
        **localizer, *request, LocalizationLimits{}, config->ransac, *mounting);
    if (!local.ok()) return ReportFatal(kCommand, local.status());
    response = *local;
  } else {
    StatusOr<RpcClientOptions> rpc = ToRpcClientOptions(flags.rpc);
    if (!rpc.ok()) return ReportFatal(kCommand, rpc.status());
    auto stub = v1::Localization::NewStub(CreateLocalizerChannel(*rpc));
    // --wait: a starting server answers UNAVAILABLE until its model is loaded; retry.
    const auto give_up = std::chrono::steady_clock::now() +
                         std::chrono::duration<double>(flags.rpc.wait_s);
    grpc::Status s;
    while (true) {
      grpc::ClientContext context;
      PrepareClientContext(*rpc, &context);
      if (flags.rpc.wait_s > 0) context.set_wait_for_ready(true);
      s = stub->LocalizePair(&context, *request, &response);
      if (s.error_code() != grpc::StatusCode::UNAVAILABLE ||
          std::chrono::steady_clock::now() >= give_up) {
        break;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(200));
    }
    if (!s.ok()) {
      return ReportFatal(kCommand, FromGrpcStatus(s).WithContext("--server " + flags.rpc.server));
    }
  }
  const std::string out =
      flags.json ? LocalizeResponseJson(response) + "\n" : FormatLocalizeResponse(response);
  std::fputs(out.c_str(), stdout);
  return 0;
}

}  // namespace

StatusOr<v1::LocalizePairRequest> BuildLocalizeRequest(const LocalizeFiles& files,
                                                       const StereoCalibration& calibration,
                                                       const std::string& method,
                                                       const RansacOptions& ransac) {
  v1::LocalizePairRequest request;
  const std::pair<const std::string*, v1::Image*> images[] = {
      {&files.source_left, request.mutable_source()->mutable_left()},
      {&files.source_right, request.mutable_source()->mutable_right()},
      {&files.target_left, request.mutable_target()->mutable_left()},
      {&files.target_right, request.mutable_target()->mutable_right()}};
  const char* flag_names[] = {"--source-left", "--source-right", "--target-left",
                              "--target-right"};
  for (int i = 0; i < 4; ++i) {
    StatusOr<std::string> bytes = ReadFileToString(*images[i].first);
    if (!bytes.ok()) return bytes.status().WithContext(flag_names[i]);
    images[i].second->set_encoded(std::move(*bytes));
  }
  ToProto(calibration, request.mutable_source()->mutable_calibration());
  ToProto(calibration, request.mutable_target()->mutable_calibration());
  request.set_method(method);
  EncodeRansacOptions(ransac, request.mutable_ransac());
  return request;
}

StatusOr<v1::LocalizePairResponse> LocalizeRequestLocally(const Localizer& localizer,
                                                          const v1::LocalizePairRequest& request,
                                                          LocalizationLimits limits,
                                                          const RansacOptions& ransac_defaults,
                                                          const CameraMounting& mounting) {
  limits.size_multiple = localizer.size_multiple();
  NOCTUA_ASSIGN_OR_RETURN(DecodedLocalizeRequest decoded,
                          DecodeLocalizeRequest(request, limits, ransac_defaults));
  if (!decoded.source) {
    return InvalidArgumentError("source_keyframe_id: only a noctua-localizer keeps keyframes");
  }
  if (!decoded.method.empty() && decoded.method != localizer.method()) {
    return FailedPreconditionError(fmt::format("method: the localizer is '{}', not '{}'",
                                               localizer.method(), decoded.method));
  }
  NOCTUA_ASSIGN_OR_RETURN(LocalizationResult result,
                          localizer.Localize(*decoded.source, decoded.target, decoded.ransac));
  StageTimings timings = result.timings;
  timings.decode_ms += decoded.decode_ms;
  v1::LocalizePairResponse response;
  EncodeLocalizeResponse(result, timings, 0.0, false, decoded.include_matches, mounting,
                         &response);
  return response;
}

std::string LocalizeResponseJson(const v1::LocalizePairResponse& r) {
  nlohmann::json j;
  j["outcome"] = r.outcome_name();
  j["localized"] = r.outcome() == v1::OUTCOME_LOCALIZED;
  j["T_target_source"] = NumberArray(r.t_target_source().matrix());
  j["translation"] = NumberArray(r.t_target_source().translation());
  j["quaternion"] = NumberArray(r.t_target_source().quaternion());
  j["vehicle"] = {{"x", r.vehicle().x()}, {"y", r.vehicle().y()}, {"yaw", r.vehicle().yaw()}};
  j["inliers"] = r.inliers();
  j["candidates"] = r.candidates();
  j["inlier_ratio"] = r.inlier_ratio();
  j["method"] = r.method();
  j["model_version"] = r.model_version();
  const v1::StageTimings& t = r.timings();
  j["timings_ms"] = {{"queue", t.queue_ms()},         {"decode", t.decode_ms()},
                     {"disparity", t.disparity_ms()}, {"networks", t.networks_ms()},
                     {"matching", t.matching_ms()},   {"ransac", t.ransac_ms()},
                     {"total", t.total_ms()}};
  return j.dump();
}

std::string FormatLocalizeResponse(const v1::LocalizePairResponse& r) {
  std::string out = fmt::format("outcome: {} ({} inliers of {} candidates, ratio {:.3f})\n",
                                r.outcome_name(), r.inliers(), r.candidates(), r.inlier_ratio());
  const auto& m = r.t_target_source().matrix();
  if (m.size() == 16) {
    out += "T_target_source (p_t = T p_s, left-camera frames, row-major):\n";
    for (int row = 0; row < 4; ++row) {
      out += fmt::format("  {:12.6f} {:12.6f} {:12.6f} {:12.6f}\n", m[4 * row], m[4 * row + 1],
                         m[4 * row + 2], m[4 * row + 3]);
    }
  }
  out += fmt::format("vehicle frame: x {:.4f} m, y {:.4f} m, yaw {:.3f} deg\n", r.vehicle().x(),
                     r.vehicle().y(), r.vehicle().yaw() * 180.0 / M_PI);
  const v1::StageTimings& t = r.timings();
  out += fmt::format(
      "model {}; ms: decode {:.1f}, disparity {:.1f}, networks {:.1f}, matching {:.1f}, ransac "
      "{:.1f}, total {:.1f}\n",
      r.model_version(), t.decode_ms(), t.disparity_ms(), t.networks_ms(), t.matching_ms(),
      t.ransac_ms(), t.total_ms());
  return out;
}

void AddLocalizeCommand(CLI::App* app, const CommonFlags* common, std::function<int()>* run) {
  auto flags = std::make_shared<LocalizeFlags>();
  CLI::App* cmd = app->add_subcommand(
      "localize",
      "Localize a target (night) stereo pair against a source (day) pair: locally, or through "
      "a noctua-localizer with --server");
  cmd->add_option("--source-left", flags->files.source_left, "Source (map) left image, PNG/JPEG")
      ->required();
  cmd->add_option("--source-right", flags->files.source_right, "Source right image")->required();
  cmd->add_option("--target-left", flags->files.target_left, "Target (live) left image")
      ->required();
  cmd->add_option("--target-right", flags->files.target_right, "Target right image")->required();
  cmd->add_option("--calib", flags->calib_file,
                  "Calibration JSON (calibration.json of the dataset layout: fu, fv, cu, cv, "
                  "baseline)");
  cmd->add_option("--fu", flags->fu, "Horizontal focal length (pixels), instead of --calib");
  cmd->add_option("--fv", flags->fv, "Vertical focal length (pixels)");
  cmd->add_option("--cu", flags->cu, "Principal point u (pixels)");
  cmd->add_option("--cv", flags->cv, "Principal point v (pixels)");
  cmd->add_option("--baseline", flags->baseline, "Stereo baseline (metres)");
  cmd->add_option("--method", flags->method,
                  "Method (joint, featnet, sift, ...); with --server: the method expected of "
                  "the server (empty: whatever it serves)");
  cmd->add_option("--checkpoint", flags->checkpoint, "Model checkpoint (learned methods, local)");
  cmd->add_option("--device", flags->device, "Device for the networks (local)")
      ->capture_default_str();
  AddRpcFlags(cmd, "HOST:PORT of a noctua-localizer: localize through the LocalizePair RPC",
              &flags->rpc);
  cmd->add_flag("--json", flags->json,
                "Print one JSON object (T_target_source row-major, inliers, outcome, ...)");
  cmd->callback([common, flags, run] {
    *run = [common, flags] { return Run(*common, *flags); };
  });
}

}  // namespace noctua
