#include "core/localize/evaluation.h"

#include <chrono>
#include <list>
#include <unordered_map>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "core/data/image_codec.h"
#include "core/geometry/sun.h"

namespace noctua {
namespace {

struct VertexHash {
  size_t operator()(const VertexId& v) const {
    return std::hash<int64_t>()((static_cast<int64_t>(v.run) << 32) ^ v.pose);
  }
};

StatusOr<StereoFrame> LoadFrame(const UtiasDataset& d, const VertexId& v) {
  StereoFrame f;
  NOCTUA_ASSIGN_OR_RETURN(f.left, ReadImageFile(d.layout.ImagePath(v, StereoSide::kLeft), 3));
  NOCTUA_ASSIGN_OR_RETURN(f.right, ReadImageFile(d.layout.ImagePath(v, StereoSide::kRight), 3));
  f.calibration = d.calibration.stereo;
  return f;
}

double MsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

// A small LRU of prepared source keyframes: test pairs share map vertices. A miss adds its
// reading and preparing time to *phases.
class SourceCache {
 public:
  explicit SourceCache(size_t capacity) : capacity_(std::max<size_t>(1, capacity)) {}
  StatusOr<std::shared_ptr<const PreparedFrame>> Get(const Localizer& loc, const UtiasDataset& d,
                                                     const VertexId& v, EvalPhaseMs* phases) {
    auto it = index_.find(v);
    if (it != index_.end()) {
      order_.splice(order_.begin(), order_, it->second);
      return it->second->second;
    }
    auto t0 = std::chrono::steady_clock::now();
    NOCTUA_ASSIGN_OR_RETURN(StereoFrame f, LoadFrame(d, v));
    phases->read += MsSince(t0);
    t0 = std::chrono::steady_clock::now();
    NOCTUA_ASSIGN_OR_RETURN(std::shared_ptr<const PreparedFrame> p,
                            loc.Prepare(f, FrameRole::kSource));
    phases->prepare += MsSince(t0);
    phases->prepare_disparity += p->timings().disparity_ms;
    phases->prepare_networks += p->timings().networks_ms;
    order_.emplace_front(v, p);
    index_[v] = order_.begin();
    if (order_.size() > capacity_) {
      index_.erase(order_.back().first);
      order_.pop_back();
    }
    return p;
  }

 private:
  using Entry = std::pair<VertexId, std::shared_ptr<const PreparedFrame>>;
  size_t capacity_;
  std::list<Entry> order_;
  std::unordered_map<VertexId, std::list<Entry>::iterator, VertexHash> index_;
};

nlohmann::json SummaryJson(const PathErrorSummary& s) {
  return {{"pairs", s.pairs},
          {"localized", s.localized},
          {"failed", s.failed},
          {"rms_dx_m", s.rms_dx},
          {"rms_dy_m", s.rms_dy},
          {"rms_dtheta_deg", s.rms_dtheta_deg},
          {"mean_abs_dx_m", s.mean_abs_dx},
          {"mean_abs_dy_m", s.mean_abs_dy},
          {"mean_abs_dtheta_deg", s.mean_abs_dtheta_deg},
          {"median_abs_dx_m", s.median_abs_dx},
          {"median_abs_dy_m", s.median_abs_dy},
          {"median_abs_dtheta_deg", s.median_abs_dtheta_deg},
          {"mean_inliers", s.mean_inliers},
          {"success_rate", s.success_rate}};
}

nlohmann::json PhasesJson(const EvalPhaseMs& p) {
  return {{"read", p.read},
          {"prepare", p.prepare},
          {"prepare_disparity", p.prepare_disparity},
          {"prepare_networks", p.prepare_networks},
          {"match", p.match},
          {"match_networks", p.match_networks},
          {"match_matching", p.match_matching},
          {"match_ransac", p.match_ransac}};
}

// What Match itself charged to a stage: the result's timings also carry both frames' own.
double MatchShare(double total, double source, double target) {
  return std::max(0.0, total - source - target);
}

}  // namespace

EvalPhaseMs& EvalPhaseMs::operator+=(const EvalPhaseMs& o) {
  read += o.read;
  prepare += o.prepare;
  prepare_disparity += o.prepare_disparity;
  prepare_networks += o.prepare_networks;
  match += o.match;
  match_networks += o.match_networks;
  match_matching += o.match_matching;
  match_ransac += o.match_ransac;
  return *this;
}

std::string FormatPhases(const EvalPhaseMs& p) {
  return fmt::format(
      "read {:.1f} ms, prepare {:.1f} ms (disparity {:.1f}, networks {:.1f}), match {:.1f} ms "
      "(networks {:.1f}, matching {:.1f}, RANSAC {:.1f})",
      p.read, p.prepare, p.prepare_disparity, p.prepare_networks, p.match, p.match_networks,
      p.match_matching, p.match_ransac);
}

std::string_view DarknessName(Darkness d) {
  switch (d) {
    case Darkness::kDay: return "day";
    case Darkness::kDusk: return "dusk";
    case Darkness::kNight: return "night";
    case Darkness::kDeepNight: return "deep night";
    case Darkness::kUnknown: return "unknown";
  }
  return "unknown";
}

Darkness DarknessFromSunElevation(double e) {
  if (e > 6.0) return Darkness::kDay;
  if (e > -6.0) return Darkness::kDusk;
  if (e > -18.0) return Darkness::kNight;
  return Darkness::kDeepNight;
}

StatusOr<MethodEvaluation> Evaluate(const Localizer& localizer, const UtiasDataset& dataset,
                                    const std::vector<Sample>& samples_in,
                                    const NoctuaConfig& config, const EvalOptions& options,
                                    const std::function<void(int64_t, int64_t)>& progress) {
  NOCTUA_ASSIGN_OR_RETURN(CameraMounting mount, dataset.calibration.Mounting());
  std::vector<Sample> samples = samples_in;
  if (options.max_pairs > 0 && static_cast<int64_t>(samples.size()) > options.max_pairs) {
    samples.resize(static_cast<size_t>(options.max_pairs));
  }
  // Darkness of each run, from its local time.
  std::map<int, Darkness> darkness;
  for (const RunData& run : dataset.runs) {
    StatusOr<double> hour = RunLocalHour(run, config.data.pairs.utc_offset_hours);
    if (!hour.ok()) {
      darkness[run.run] = Darkness::kUnknown;
      continue;
    }
    double elevation = 0, azimuth = 0;
    SunPosition(options.latitude_deg, options.day_of_year, *hour, &elevation, &azimuth);
    darkness[run.run] = DarknessFromSunElevation(elevation);
  }

  MethodEvaluation out;
  out.method = std::string(localizer.method());
  out.model_version = localizer.model_version();
  PathErrorAccumulator all;
  std::map<Darkness, PathErrorAccumulator> split;
  SourceCache cache(static_cast<size_t>(options.source_cache));
  double total_ms = 0;
  EvalPhaseMs phase_sums;
  for (size_t i = 0; i < samples.size(); ++i) {
    const Sample& s = samples[i];
    const auto t0 = std::chrono::steady_clock::now();
    PairOutcome o;
    NOCTUA_ASSIGN_OR_RETURN(std::shared_ptr<const PreparedFrame> src,
                            cache.Get(localizer, dataset, s.source, &o.phases));
    auto t = std::chrono::steady_clock::now();
    NOCTUA_ASSIGN_OR_RETURN(StereoFrame tf, LoadFrame(dataset, s.target));
    o.phases.read += MsSince(t);
    t = std::chrono::steady_clock::now();
    NOCTUA_ASSIGN_OR_RETURN(std::shared_ptr<const PreparedFrame> tgt,
                            localizer.Prepare(tf, FrameRole::kTarget));
    o.phases.prepare += MsSince(t);
    o.phases.prepare_disparity += tgt->timings().disparity_ms;
    o.phases.prepare_networks += tgt->timings().networks_ms;
    t = std::chrono::steady_clock::now();
    NOCTUA_ASSIGN_OR_RETURN(LocalizationResult r, localizer.Match(*src, *tgt, config.ransac));
    o.phases.match = MsSince(t);
    const StageTimings& st = src->timings();
    const StageTimings& tt = tgt->timings();
    o.phases.match_networks = MatchShare(r.timings.networks_ms, st.networks_ms, tt.networks_ms);
    o.phases.match_matching = MatchShare(r.timings.matching_ms, st.matching_ms, tt.matching_ms);
    o.phases.match_ransac = MatchShare(r.timings.ransac_ms, st.ransac_ms, tt.ransac_ms);
    phase_sums += o.phases;
    o.sample_id = s.id;
    o.target_run = s.target.run;
    o.darkness = darkness.count(s.target.run) ? darkness[s.target.run] : Darkness::kUnknown;
    o.localized = r.localized();
    o.inliers = r.inliers;
    o.translation_sigma = r.translation_sigma;
    o.ms = MsSince(t0);
    total_ms += o.ms;
    if (o.localized) {
      o.error = ComputePathError(mount.ToVehicle(r.T_target_source), mount.ToVehicle(s.T_ts));
      all.AddLocalized(o.error, o.inliers);
      split[o.darkness].AddLocalized(o.error, o.inliers);
    } else {
      all.AddFailure(o.inliers);
      split[o.darkness].AddFailure(o.inliers);
    }
    out.pairs.push_back(o);
    if (progress) progress(static_cast<int64_t>(i + 1), static_cast<int64_t>(samples.size()));
  }
  out.overall = all.Summary();
  for (const auto& [d, acc] : split) out.by_darkness[d] = acc.Summary();
  out.mean_ms = samples.empty() ? 0 : total_ms / static_cast<double>(samples.size());
  if (!samples.empty()) {
    const double n = static_cast<double>(samples.size());
    EvalPhaseMs& m = out.mean_phases;
    m.read = phase_sums.read / n;
    m.prepare = phase_sums.prepare / n;
    m.prepare_disparity = phase_sums.prepare_disparity / n;
    m.prepare_networks = phase_sums.prepare_networks / n;
    m.match = phase_sums.match / n;
    m.match_networks = phase_sums.match_networks / n;
    m.match_matching = phase_sums.match_matching / n;
    m.match_ransac = phase_sums.match_ransac / n;
  }
  return out;
}

std::string FormatEvaluationTable(const std::vector<MethodEvaluation>& evals, bool by_darkness) {
  // Errors are RMS and median |.| over the localized pairs; "-" where none was localized.
  std::string out = fmt::format(
      "{:<24} {:<11} {:>6} {:>9} {:>8} {:>9} {:>8} {:>10} {:>9} {:>8} {:>8} {:>7}\n", "method",
      "darkness", "pairs", "dx (m)", "med", "dy (m)", "med", "dth (deg)", "med", "inliers",
      "success", "failed");
  auto error = [](const PathErrorSummary& s, double v, int width, int precision) {
    if (!s.has_errors()) return fmt::format("{:>{}}", "-", width);
    return fmt::format("{:>{}.{}f}", v, width, precision);
  };
  auto row = [&](const std::string& m, std::string_view d, const PathErrorSummary& s) {
    out += fmt::format("{:<24} {:<11} {:>6} {} {} {} {} {} {} {:>8.1f} {:>7.1f}% {:>7}\n", m, d,
                       s.pairs, error(s, s.rms_dx, 9, 4), error(s, s.median_abs_dx, 8, 4),
                       error(s, s.rms_dy, 9, 4), error(s, s.median_abs_dy, 8, 4),
                       error(s, s.rms_dtheta_deg, 10, 3), error(s, s.median_abs_dtheta_deg, 9, 3),
                       s.mean_inliers, 100.0 * s.success_rate, s.failed);
  };
  for (const MethodEvaluation& e : evals) {
    row(e.method, "all", e.overall);
    if (by_darkness) {
      for (const auto& [d, s] : e.by_darkness) row("", DarknessName(d), s);
    }
  }
  return out;
}

std::string EvaluationsToJson(const std::vector<MethodEvaluation>& evals) {
  nlohmann::json arr = nlohmann::json::array();
  for (const MethodEvaluation& e : evals) {
    nlohmann::json j = {{"method", e.method},
                        {"model_version", e.model_version},
                        {"overall", SummaryJson(e.overall)},
                        {"mean_ms_per_pair", e.mean_ms},
                        {"mean_ms_per_pair_by_phase", PhasesJson(e.mean_phases)}};
    for (const auto& [d, s] : e.by_darkness) j["by_darkness"][std::string(DarknessName(d))] = SummaryJson(s);
    nlohmann::json pairs = nlohmann::json::array();
    for (const PairOutcome& p : e.pairs) {
      pairs.push_back({{"sample_id", p.sample_id},
                       {"target_run", p.target_run},
                       {"darkness", DarknessName(p.darkness)},
                       {"localized", p.localized},
                       {"dx_m", p.error.dx},
                       {"dy_m", p.error.dy},
                       {"dtheta_deg", p.error.dtheta_deg},
                       {"inliers", p.inliers},
                       {"translation_sigma_m", p.translation_sigma},
                       {"ms", p.ms},
                       {"ms_by_phase", PhasesJson(p.phases)}});
    }
    j["pairs"] = std::move(pairs);
    arr.push_back(std::move(j));
  }
  return arr.dump(2) + "\n";
}

}  // namespace noctua
