// Localizer: an image pair in, the relative pose out. The one pipeline that `noctua
// localize`, `noctua eval` and the LocalizePair service all call, for every method of the
// registry (core/models/method_registry.h).
//
// Localization is split in two so that a map keyframe's work is done once:
//   Prepare(frame, role)  decode-independent per-frame work: disparity, the image transform
//                         (TransNet transforms targets only), features. The result is
//                         immutable and may be cached and shared across threads.
//   Match(source, target) matching, 3D points, RANSAC, pose.
// Localize() does both. A pair that cannot be localized is an OK status with an outcome
// that says why (too few inliers, ...); bad input is INVALID_ARGUMENT naming the field.
// Thread-safety: every method of a Localizer may be called concurrently.
#ifndef NOCTUA_CORE_LOCALIZE_LOCALIZER_H_
#define NOCTUA_CORE_LOCALIZE_LOCALIZER_H_

#include <cstddef>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "core/data/image.h"
#include "core/geometry/frames.h"
#include "core/geometry/pose_estimate.h"
#include "core/geometry/ransac.h"
#include "core/geometry/stereo_camera.h"
#include "core/util/status.h"

namespace noctua {

struct NoctuaConfig;

// Which side of a pair a frame is on. Source = day map keyframe, target = night live frame.
enum class FrameRole { kSource, kTarget };

// A rectified stereo pair with the calibration at its image size.
struct StereoFrame {
  Image left;   // 8-bit grey or RGB
  Image right;  // same size as left
  StereoCalibration calibration;
};

// Wall time spent in each stage, milliseconds.
struct StageTimings {
  double decode_ms = 0;     // filled by callers that decode (the service, the CLI)
  double disparity_ms = 0;  // stereo matching of both frames
  double networks_ms = 0;   // image transform and feature networks
  double matching_ms = 0;   // descriptor matching and 3D points
  double ransac_ms = 0;     // outlier rejection and pose
  double total_ms() const {
    return decode_ms + disparity_ms + networks_ms + matching_ms + ransac_ms;
  }
  StageTimings& operator+=(const StageTimings& o);
};

// Method-specific prepared state of one frame. Immutable once created.
class PreparedFrame {
 public:
  virtual ~PreparedFrame() = default;
  virtual FrameRole role() const = 0;
  virtual int width() const = 0;
  virtual int height() const = 0;
  // Approximate heap footprint, for cache budgets.
  virtual size_t memory_bytes() const = 0;
  const StageTimings& timings() const { return timings_; }

 protected:
  StageTimings timings_;
};

// The pose estimate, and what served it.
struct LocalizationResult : PoseEstimate {
  StageTimings timings;  // Prepare of both frames + Match
  std::string method;
  std::string model_version;
};

class Localizer {
 public:
  virtual ~Localizer() = default;

  virtual std::string_view method() const = 0;
  // "<method>@<checkpoint hash or 'builtin'>": which model answered.
  virtual const std::string& model_version() const = 0;
  // Image sizes must be multiples of this (16 for the learned methods, 1 for classical).
  virtual int size_multiple() const = 0;

  virtual StatusOr<std::shared_ptr<const PreparedFrame>> Prepare(const StereoFrame& frame,
                                                                 FrameRole role) const = 0;
  // INVALID_ARGUMENT when the frames were prepared by another localizer, with the wrong
  // roles, or at different sizes.
  virtual StatusOr<LocalizationResult> Match(const PreparedFrame& source,
                                             const PreparedFrame& target,
                                             const RansacOptions& ransac) const = 0;

  // One pair of a MatchBatch; the frames are not owned.
  struct PairRef {
    const PreparedFrame* source = nullptr;
    const PreparedFrame* target = nullptr;
  };
  // Matches several pairs under the same RANSAC options; element i answers pairs[i] exactly as
  // Match would (an error for that pair alone). The learned methods run pairs of one size and
  // calibration through the networks and the matcher as one batch, and each such result's
  // network, matching and RANSAC timings are those of the whole batch; this default matches
  // the pairs one by one.
  virtual std::vector<StatusOr<LocalizationResult>> MatchBatch(
      const std::vector<PairRef>& pairs, const RansacOptions& ransac) const;

  // Prepare both, then Match.
  StatusOr<LocalizationResult> Localize(const StereoFrame& source, const StereoFrame& target,
                                        const RansacOptions& ransac) const;
};

// Checks a frame as any localizer needs it: non-empty, left/right same size, sizes multiples
// of `size_multiple`, valid calibration. `field` prefixes messages ("source", "target").
Status ValidateStereoFrame(const StereoFrame& frame, int size_multiple, std::string_view field);

struct LocalizerSpec {
  std::string method;      // a registry name: "featnet", "joint", "sift", ...
  std::string checkpoint;  // the trained model; empty for the classical methods
  std::string device = "cpu";
};

// Builds the localizer for `spec.method`. INVALID_ARGUMENT for an unknown method or a
// learned method without a checkpoint; checkpoint errors as ReadCheckpoint reports them.
StatusOr<std::unique_ptr<Localizer>> CreateLocalizer(const LocalizerSpec& spec,
                                                     const NoctuaConfig& config);

}  // namespace noctua

#endif  // NOCTUA_CORE_LOCALIZE_LOCALIZER_H_
