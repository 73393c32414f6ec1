// Evaluation of a Localizer on a manifest's test pairs: the paper's Table 1 columns (RMS dx,
// dy, dtheta in the vehicle frame, mean inliers) plus success rate and failures, overall and
// split by how dark the target (live) run was. Used by `noctua eval`, locally or through
// the LocalizePair service (any Localizer).
//
// Darkness comes from the sun's elevation at the target run's local time (its image
// timestamps): day above 6 degrees, dusk down to -6 (civil twilight), night down to -18
// (astronomical twilight), deep night below. Runs without timestamps count as "unknown".
// Thread-safety: Evaluate calls the localizer from one thread.
#ifndef NOCTUA_CORE_LOCALIZE_EVALUATION_H_
#define NOCTUA_CORE_LOCALIZE_EVALUATION_H_

#include <functional>
#include <map>
#include <string>
#include <vector>

#include "core/config/config.h"
#include "core/data/samples.h"
#include "core/data/utias_layout.h"
#include "core/geometry/path_errors.h"
#include "core/localize/localizer.h"

namespace noctua {

enum class Darkness { kDay, kDusk, kNight, kDeepNight, kUnknown };
std::string_view DarknessName(Darkness d);
Darkness DarknessFromSunElevation(double elevation_deg);

struct EvalOptions {
  int64_t max_pairs = 0;        // 0: every test pair
  double latitude_deg = 43.78;  // UTIAS, Toronto
  int day_of_year = 230;        // mid August (In-the-Dark: summer 2016; the renderer's default)
  int source_cache = 64;        // prepared map keyframes kept while evaluating
};

// Where one pair's wall time went, measured by Evaluate around the Localizer's calls (so for
// any localizer, local or remote): reading and decoding images, Prepare of the frames (a map
// keyframe only when the cache misses it), Match; and what the localizer charged to stages
// (StageTimings; 0 where it reports none): within Prepare, the frames' stereo matching and
// networks; within Match, its networks, matching and RANSAC.
struct EvalPhaseMs {
  double read = 0;
  double prepare = 0;
  double prepare_disparity = 0;
  double prepare_networks = 0;
  double match = 0;
  double match_networks = 0;
  double match_matching = 0;
  double match_ransac = 0;
  EvalPhaseMs& operator+=(const EvalPhaseMs& o);
};

struct PairOutcome {
  int64_t sample_id = 0;
  int target_run = 0;
  Darkness darkness = Darkness::kUnknown;
  bool localized = false;
  PathError error;  // valid when localized
  int inliers = 0;
  double translation_sigma = 0;  // metres, the pose's own uncertainty (0: not computed)
  double ms = 0;    // wall time of this pair (disparity + networks + matching + RANSAC)
  EvalPhaseMs phases;
};

struct MethodEvaluation {
  std::string method;
  std::string model_version;
  PathErrorSummary overall;
  std::map<Darkness, PathErrorSummary> by_darkness;
  std::vector<PairOutcome> pairs;
  double mean_ms = 0;
  EvalPhaseMs mean_phases;  // the mean over pairs of PairOutcome::phases
};

// "read 3 ms, prepare 40 ms (disparity 30, networks 0), match 350 ms (networks 300, matching
// 30, RANSAC 20)": a line for logs.
std::string FormatPhases(const EvalPhaseMs& p);

// progress(done, total) is called after each pair.
StatusOr<MethodEvaluation> Evaluate(const Localizer& localizer, const UtiasDataset& dataset,
                                    const std::vector<Sample>& samples, const NoctuaConfig& config,
                                    const EvalOptions& options,
                                    const std::function<void(int64_t, int64_t)>& progress = {});

// The table of the paper's Table 1 (plus success and failures), one row per method and, with
// by_darkness, one row per method and darkness class.
std::string FormatEvaluationTable(const std::vector<MethodEvaluation>& evaluations,
                                  bool by_darkness);

// Everything as JSON (per-pair outcomes included), for --json and plotting.
std::string EvaluationsToJson(const std::vector<MethodEvaluation>& evaluations);

}  // namespace noctua

#endif  // NOCTUA_CORE_LOCALIZE_EVALUATION_H_
