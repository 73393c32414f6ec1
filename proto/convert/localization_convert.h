// Conversions for noctua/v1/localization.proto: decoding and validating LocalizePair requests
// (untrusted bytes from the wire) into core types, and encoding results into responses.
//
// Every decoding error is INVALID_ARGUMENT with a message that starts with the offending
// field's path in the request ("target.left: not a PNG or JPEG image", "source.calibration.fu:
// must be finite and > 0 (got nan)", "ransac.sample_size: must be >= 3"). Images are checked
// against LocalizationLimits BEFORE any pixel buffer is allocated: the encoded size, then the
// width and height read from the PNG or JPEG header, so that a small file claiming a huge image
// cannot make the server allocate gigabytes.
// Thread-safety: pure functions.
#ifndef NOCTUA_PROTO_CONVERT_LOCALIZATION_CONVERT_H_
#define NOCTUA_PROTO_CONVERT_LOCALIZATION_CONVERT_H_

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

#include "core/data/image.h"
#include "core/data/image_header.h"
#include "core/geometry/frames.h"
#include "core/geometry/ransac.h"
#include "core/localize/localizer.h"
#include "core/util/status.h"
#include "noctua/v1/localization.pb.h"

namespace noctua {

// What the server accepts. The gRPC receive limit follows from these (MaxMessageBytes).
struct LocalizationLimits {
  int max_width = 4096;                      // pixels, per image
  int max_height = 4096;                     // pixels, per image
  int64_t max_image_bytes = int64_t{8} << 20;  // per image, encoded bytes or raw pixels
  int size_multiple = 1;                     // the serving model's Localizer::size_multiple()
  int max_ransac_iterations = 10000;         // cap on ransac.iterations and max_iterations
  int max_refit_rounds = 100;                // cap on ransac.refit_rounds

  // INVALID_ARGUMENT naming the field for nonsense values (sizes < 1, a multiple < 1, ...).
  Status Validate() const;
  // The largest message a LocalizePair request within these limits can be: four images of
  // max_image_bytes plus 1 MiB for everything else (calibrations, options, framing).
  int64_t MaxMessageBytes() const;
};

// core/data/image_header.h's PeekImageSize with the request field named in its errors:
// INVALID_ARGUMENT "<field>: ...".
StatusOr<ImageHeaderSize> PeekImageSize(std::string_view bytes, std::string_view field);

// One image of a request: size checks, then decoding (encoded) or copying (raw). 8-bit grey
// or RGB as stored.
StatusOr<Image> DecodeImageProto(const v1::Image& msg, const LocalizationLimits& limits,
                                 std::string_view field);

// A stereo pair: both images (decoded as above), left and right of the same size (a grey and
// an RGB image are both made RGB), sizes multiples of limits.size_multiple, a valid
// calibration. `field` is the pair's path ("source", "target", "keyframe").
StatusOr<StereoFrame> DecodeStereoPair(const v1::StereoPair& msg, const LocalizationLimits& limits,
                                       std::string_view field);

// `defaults` with the fields set in `msg` replaced, validated (messages name "ransac.<field>")
// and checked against the limits' iteration caps.
StatusOr<RansacOptions> DecodeRansacOptions(const v1::RansacOptions& msg,
                                            const RansacOptions& defaults,
                                            const LocalizationLimits& limits);

// A validated LocalizePair request.
struct DecodedLocalizeRequest {
  std::optional<StereoFrame> source;  // absent when the request names a keyframe
  std::string source_keyframe_id;     // non-empty when it does
  StereoFrame target;
  RansacOptions ransac;
  std::string method;         // expectation, may be empty
  std::string model_version;  // expectation, may be empty
  bool include_matches = false;
  double decode_ms = 0;  // wall time spent decoding and validating
};

// Decodes and validates everything a request carries: the source (or a non-empty,
// well-formed keyframe id: checking that it exists is the server's), the target, the source
// and target sizes agreeing, the RANSAC options over `ransac_defaults`.
StatusOr<DecodedLocalizeRequest> DecodeLocalizeRequest(const v1::LocalizePairRequest& msg,
                                                       const LocalizationLimits& limits,
                                                       const RansacOptions& ransac_defaults);

// INVALID_ARGUMENT "target: W x H differs from the source's W' x H'" (`source_field` names the
// source: "source" or "source_keyframe_id") unless the sizes agree.
Status CheckSameSize(int source_width, int source_height, int target_width, int target_height,
                     std::string_view source_field);

// Keyframe ids: "kf-" and 32 lower-case hex digits (a content hash); anything else is
// INVALID_ARGUMENT naming `field`.
Status CheckKeyframeIdSyntax(std::string_view id, std::string_view field);

v1::Outcome ToProto(RansacOutcome outcome);
// INVALID_ARGUMENT for OUTCOME_UNSPECIFIED and unknown values.
StatusOr<RansacOutcome> FromProto(v1::Outcome outcome, std::string_view field);

void ToProto(const StageTimings& timings, double queue_ms, v1::StageTimings* msg);
StageTimings FromProto(const v1::StageTimings& msg);

// x, y and yaw (atan2(R_10, R_00)) of a vehicle-frame relative pose.
void ToProto(const VehicleRelativePose& pose, v1::PlanarPose* msg);

// Fills a response from a result. `timings` replaces result.timings (the server leaves out
// the prepare time of cached keyframes and adds decoding); the vehicle pose goes through
// `mounting`.
void EncodeLocalizeResponse(const LocalizationResult& result, const StageTimings& timings,
                            double queue_ms, bool source_cached, bool include_matches,
                            const CameraMounting& mounting, v1::LocalizePairResponse* msg);

// The client side: a response back into a LocalizationResult (pose, counts, outcome, timings,
// method, version, matches). INVALID_ARGUMENT naming the field for a malformed response.
StatusOr<LocalizationResult> DecodeLocalizeResponse(const v1::LocalizePairResponse& msg);

// The client side: a frame as raw pixels (exact, nothing to decode on either side).
void EncodeStereoPairRaw(const StereoFrame& frame, v1::StereoPair* msg);
// Every field of `options` (the server then uses exactly these).
void EncodeRansacOptions(const RansacOptions& options, v1::RansacOptions* msg);

}  // namespace noctua

#endif  // NOCTUA_PROTO_CONVERT_LOCALIZATION_CONVERT_H_
