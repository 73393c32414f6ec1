// `noctua localize`: one stereo pair against another, locally (CreateLocalizer) or through a
// noctua-localizer (--server). Both paths build the same LocalizePair request from the files,
// decode and validate it with the same code (proto/convert/localization_convert.h) and print
// the same response, so the same inputs give the same pose either way.
//
//   noctua localize --source-left A --source-right B --target-left C --target-right D
//       (--calib FILE | --fu F --fv F --cu C --cv C --baseline B) --method NAME
//       [--checkpoint FILE] [--server HOST:PORT [--token-file F] [--tls [--tls-ca F]]] [--json]
#ifndef NOCTUA_CLIENT_LOCALIZE_COMMAND_H_
#define NOCTUA_CLIENT_LOCALIZE_COMMAND_H_

#include <functional>
#include <string>

#include <CLI/CLI.hpp>

#include "core/config/command_line.h"
#include "core/geometry/frames.h"
#include "core/localize/localizer.h"
#include "noctua/v1/localization.pb.h"
#include "proto/convert/localization_convert.h"

namespace noctua {

// Registers the subcommand; `run` is set to the function main() calls when it was chosen.
void AddLocalizeCommand(CLI::App* app, const CommonFlags* common, std::function<int()>* run);

struct LocalizeFiles {
  std::string source_left, source_right, target_left, target_right;
};

// The request `noctua localize` sends: the four files' bytes as they are (PNG or JPEG), the
// calibration for both pairs, `method` as the expected method (may be empty) and every RANSAC
// field from `ransac`. NOT_FOUND / INTERNAL naming the flag for unreadable files.
StatusOr<v1::LocalizePairRequest> BuildLocalizeRequest(const LocalizeFiles& files,
                                                       const StereoCalibration& calibration,
                                                       const std::string& method,
                                                       const RansacOptions& ransac);

// Runs a request through `localizer` in this process as the service does: the same decoding
// and validation (with the localizer's size multiple), Localize, the same response encoding.
StatusOr<v1::LocalizePairResponse> LocalizeRequestLocally(const Localizer& localizer,
                                                          const v1::LocalizePairRequest& request,
                                                          LocalizationLimits limits,
                                                          const RansacOptions& ransac_defaults,
                                                          const CameraMounting& mounting);

// The printed forms: a few human-readable lines, or one JSON object with T_target_source (16
// numbers, row-major), translation, quaternion (w, x, y, z), vehicle {x, y, yaw}, inliers,
// candidates, inlier_ratio, outcome, localized, method, model_version and timings_ms. Numbers
// are written with 17 significant digits (exact doubles).
std::string FormatLocalizeResponse(const v1::LocalizePairResponse& response);
std::string LocalizeResponseJson(const v1::LocalizePairResponse& response);

}  // namespace noctua

#endif  // NOCTUA_CLIENT_LOCALIZE_COMMAND_H_
