#include "core/data/samples.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <set>

namespace noctua {

const char* SplitName(Split split) { return split == Split::kTrain ? "train" : "test"; }

StatusOr<RelativePose> CameraFrameLabel(const PoseGraph& graph, const CameraMounting& mounting,
                                        VertexId source, VertexId target) {
  NOCTUA_ASSIGN_OR_RETURN(SE3 T_target_source, graph.Transform(source, target));
  return mounting.ToCamera(VehicleRelativePose(T_target_source));
}

uint64_t UniformIndex(uint64_t n, std::mt19937_64& rng) {
  const uint64_t max = std::numeric_limits<uint64_t>::max();
  const uint64_t limit = max - (max % n + 1) % n;  // draws above `limit` would bias
  uint64_t x;
  do {
    x = rng();
  } while (x > limit);
  return x % n;
}

StatusOr<double> RunLocalHour(const RunData& run, double utc_offset_hours) {
  if (run.timestamps_ns.empty()) {
    return NotFoundError(fmt::format("run {} has no timestamps_images.txt", run.run));
  }
  std::vector<int64_t> ts;
  for (const auto& [pose, ns] : run.timestamps_ns) ts.push_back(ns);
  std::nth_element(ts.begin(), ts.begin() + ts.size() / 2, ts.end());
  const double seconds = static_cast<double>(ts[ts.size() / 2]) * 1e-9 + utc_offset_hours * 3600;
  double hour = std::fmod(seconds / 3600.0, 24.0);
  if (hour < 0) hour += 24;
  return hour;
}

namespace {

bool IsNight(double hour, double start, double end) {
  return start <= end ? (hour >= start && hour < end) : (hour >= start || hour < end);
}

std::string RunList(const std::vector<int>& runs) {
  return fmt::format("{}", fmt::join(runs, ","));
}

}  // namespace

StatusOr<SplitPlan> PlanSplits(const UtiasDataset& dataset, const PairOptions& o) {
  NOCTUA_RETURN_IF_ERROR(o.Validate());
  SplitPlan plan;
  plan.reference_run = o.reference_run;
  if (dataset.FindRun(o.reference_run) == nullptr) {
    return NotFoundError(fmt::format("reference run {} is not in the dataset {}", o.reference_run,
                                     dataset.layout.root()));
  }
  std::vector<int> query = o.query_runs;
  if (query.empty()) {
    int with_times = 0;
    for (const RunData& r : dataset.runs) {
      if (r.run == o.reference_run) continue;
      StatusOr<double> hour = RunLocalHour(r, o.utc_offset_hours);
      if (!hour.ok()) continue;
      ++with_times;
      if (IsNight(*hour, o.night_start_hour, o.night_end_hour)) query.push_back(r.run);
    }
    if (query.empty()) {
      return FailedPreconditionError(fmt::format(
          "no night query run found ({} runs have timestamps; night is local {}h to {}h at UTC "
          "{:+g} h): pass the query runs explicitly (data.pairs.query_runs / --query-runs)",
          with_times, o.night_start_hour, o.night_end_hour, o.utc_offset_hours));
    }
  }
  std::sort(query.begin(), query.end());
  query.erase(std::unique(query.begin(), query.end()), query.end());
  for (int r : query) {
    if (r == o.reference_run) {
      return InvalidArgumentError(fmt::format("query runs contain the reference run {}", r));
    }
    if (dataset.FindRun(r) == nullptr) {
      return NotFoundError(fmt::format("query run {} is not in the dataset", r));
    }
  }
  std::vector<int> test = o.test_runs;
  if (test.empty()) {
    if (o.test_pairs == 0) {
      // Everything trains.
    } else if (o.train_pairs == 0) {
      test = query;
    } else {
      if (query.size() < 2) {
        return FailedPreconditionError(fmt::format(
            "one query run ({}) cannot be split by run into train and test: give more query "
            "runs, or set test_pairs or train_pairs to 0",
            RunList(query)));
      }
      const size_t n = query.size();
      const size_t n_test = std::max<size_t>(1, static_cast<size_t>(std::lround(n / 3.0)));
      for (size_t k = 0; k < n_test; ++k) test.push_back(query[(2 * k + 1) * n / (2 * n_test)]);
    }
  }
  std::sort(test.begin(), test.end());
  test.erase(std::unique(test.begin(), test.end()), test.end());
  for (int r : test) {
    if (!std::binary_search(query.begin(), query.end(), r)) {
      return InvalidArgumentError(
          fmt::format("test run {} is not one of the query runs {}", r, RunList(query)));
    }
  }
  for (int r : query) {
    if (!std::binary_search(test.begin(), test.end(), r)) plan.train_runs.push_back(r);
  }
  plan.test_runs = test;
  if (o.train_pairs > 0 && plan.train_runs.empty()) {
    return FailedPreconditionError("training pairs requested but every query run is a test run");
  }
  if (o.test_pairs > 0 && plan.test_runs.empty()) {
    return FailedPreconditionError("test pairs requested but no query run is a test run");
  }
  return plan;
}

std::vector<std::pair<VertexId, VertexId>> CandidatePairs(const PoseGraph& graph, int reference_run,
                                                          const std::vector<int>& runs,
                                                          int max_topological_distance) {
  std::vector<std::pair<VertexId, VertexId>> pairs;  // (source, target)
  for (int run : runs) {
    for (VertexId target : graph.RunVertices(run)) {
      std::vector<VertexId> sources;
      for (const auto& [v, d] : graph.Neighbours(target, max_topological_distance)) {
        if (v.run == reference_run) sources.push_back(v);
      }
      std::sort(sources.begin(), sources.end());
      for (VertexId s : sources) pairs.emplace_back(s, target);
    }
  }
  return pairs;
}

namespace {

StatusOr<std::vector<Sample>> Draw(const UtiasDataset& dataset, const PoseGraph& graph,
                                   const CameraMounting& mounting, const PairOptions& o,
                                   const SplitPlan& plan, Split split, int64_t first_id) {
  const std::vector<int>& runs = split == Split::kTrain ? plan.train_runs : plan.test_runs;
  const int count = split == Split::kTrain ? o.train_pairs : o.test_pairs;
  std::vector<Sample> out;
  if (count == 0) return out;
  std::vector<std::pair<VertexId, VertexId>> pool =
      CandidatePairs(graph, plan.reference_run, runs, o.max_topological_distance);
  if (pool.size() < static_cast<size_t>(count)) {
    return FailedPreconditionError(fmt::format(
        "{} split: {} pairs requested but runs {} offer only {} (live vertex within {} edges of "
        "a vertex of reference run {}) in {}",
        SplitName(split), count, RunList(runs), pool.size(), o.max_topological_distance,
        plan.reference_run, dataset.layout.root()));
  }
  // Independent streams per split, so changing one count leaves the other split's draw alone.
  std::mt19937_64 rng(static_cast<uint64_t>(o.seed) * 2 + (split == Split::kTrain ? 0 : 1));
  for (size_t i = 0; i < static_cast<size_t>(count); ++i) {  // partial Fisher-Yates
    const size_t j = i + UniformIndex(pool.size() - i, rng);
    std::swap(pool[i], pool[j]);
  }
  out.reserve(count);
  for (int i = 0; i < count; ++i) {
    Sample s;
    s.id = first_id + i;
    s.source = pool[i].first;
    s.target = pool[i].second;
    NOCTUA_ASSIGN_OR_RETURN(s.T_ts, CameraFrameLabel(graph, mounting, s.source, s.target));
    out.push_back(s);
  }
  return out;
}

}  // namespace

StatusOr<SampledPairs> SamplePairs(const UtiasDataset& dataset, const PoseGraph& graph,
                                   const PairOptions& options) {
  SampledPairs out;
  NOCTUA_ASSIGN_OR_RETURN(out.plan, PlanSplits(dataset, options));
  NOCTUA_ASSIGN_OR_RETURN(CameraMounting mounting, dataset.calibration.Mounting());
  NOCTUA_ASSIGN_OR_RETURN(out.train,
                          Draw(dataset, graph, mounting, options, out.plan, Split::kTrain, 0));
  NOCTUA_ASSIGN_OR_RETURN(out.test, Draw(dataset, graph, mounting, options, out.plan, Split::kTest,
                                         static_cast<int64_t>(out.train.size())));
  return out;
}

}  // namespace noctua
