// Training and test samples drawn from the pose graph by the paper's protocol: a map (source)
// vertex on the daytime reference run and a live (target) vertex on a night query run, close
// in the graph; the label is the camera-frame T_ts (p_t = T_ts p_s, left-camera frames).
// Deterministic: the same dataset, options and seed give the same samples on every platform
// (a std::mt19937_64 stream, whose output the standard fixes, with our own bounded draws).
// Thread-safety: pure functions.
#ifndef NOCTUA_CORE_DATA_SAMPLES_H_
#define NOCTUA_CORE_DATA_SAMPLES_H_

#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include "core/data/data_options.h"
#include "core/data/pose_graph.h"
#include "core/data/utias_layout.h"
#include "core/geometry/frames.h"
#include "core/util/status.h"

namespace noctua {

struct Sample {
  int64_t id = 0;     // unique within a manifest
  VertexId source;    // map vertex (reference run, day)
  VertexId target;    // live vertex (query run, night)
  RelativePose T_ts;  // p_t = T_ts p_s
};

enum class Split { kTrain, kTest };
const char* SplitName(Split split);  // "train", "test"

// THE conversion from the vehicle-frame pose graph to a sample's camera-frame label:
// T_v = T_target_source composed along the graph (vehicle frames), then
// T_ts = T_sv T_v T_sv^-1 (CameraMounting::ToCamera). Every label in Noctua comes from here.
StatusOr<RelativePose> CameraFrameLabel(const PoseGraph& graph, const CameraMounting& mounting,
                                        VertexId source, VertexId target);

// Which runs play which part.
struct SplitPlan {
  int reference_run = 0;
  std::vector<int> train_runs;  // ascending
  std::vector<int> test_runs;   // ascending, disjoint from train_runs
};

// The local hour of day (in [0, 24)) of a run's median image time; NOT_FOUND without
// timestamps.
StatusOr<double> RunLocalHour(const RunData& run, double utc_offset_hours);

// Query runs from the options (or from the night rule on timestamps) and their division into
// train and test runs (the options' test_runs, or every third query run spread evenly).
// FAILED_PRECONDITION when no query run can be found, naming what to pass.
StatusOr<SplitPlan> PlanSplits(const UtiasDataset& dataset, const PairOptions& options);

struct SampledPairs {
  SplitPlan plan;
  std::vector<Sample> train;  // ids 0 .. train.size() - 1
  std::vector<Sample> test;   // ids continue after the training ids
};

// Draws options.train_pairs and options.test_pairs distinct pairs without replacement from all
// (reference vertex, query vertex) pairs within options.max_topological_distance edges.
// FAILED_PRECONDITION when a split offers fewer pairs than requested (with the count).
StatusOr<SampledPairs> SamplePairs(const UtiasDataset& dataset, const PoseGraph& graph,
                                   const PairOptions& options);

// Every candidate pair of `runs` against the reference run, ascending by (target, source).
std::vector<std::pair<VertexId, VertexId>> CandidatePairs(const PoseGraph& graph, int reference_run,
                                                          const std::vector<int>& runs,
                                                          int max_topological_distance);

// A uniform integer in [0, n) from `rng` by rejection (platform-independent, unlike
// std::uniform_int_distribution). n >= 1.
uint64_t UniformIndex(uint64_t n, std::mt19937_64& rng);

}  // namespace noctua

#endif  // NOCTUA_CORE_DATA_SAMPLES_H_
