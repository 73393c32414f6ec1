// A rendered dataset in memory: the world, the runs' keyframes, and stereo frames rendered on
// demand (images through the sensor model, true depth), plus the pose-graph edges exactly as
// the UTIAS layout stores them. RenderDataset writes it all through UtiasWriter.
//
// Edges (utias_layout.h): the teach run links each keyframe i to i + 1 with
// T_other_own = T_(0,i+1)_(0,i); a repeat keyframe j of run r links to its nearest teach
// keyframe k with T_(0,k)_(r,j); vehicle frames, p_other = T p_own, from the true poses.
// Thread-safety: immutable after Create; RenderFrame and RenderAt may run concurrently.
#ifndef NOCTUA_CORE_DATA_SYNTH_SYNTHESIZER_H_
#define NOCTUA_CORE_DATA_SYNTH_SYNTHESIZER_H_

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "core/data/image.h"
#include "core/data/synth/environment.h"
#include "core/data/synth/renderer.h"
#include "core/data/synth/sensor.h"
#include "core/data/synth/synth_options.h"
#include "core/data/synth/trajectory.h"
#include "core/data/synth/world.h"
#include "core/data/utias_layout.h"
#include "core/geometry/camera_options.h"
#include "core/util/status.h"

namespace noctua::synth {

struct StereoFrame {
  Image left, right;                   // 8-bit RGB, width x height
  FloatImage depth_left, depth_right;  // camera-frame z (m), +inf for the sky
  Exposure exposure;
  Environment environment;
};

class Synthesizer {
 public:
  // Builds the world and plans the runs. The calibration is `camera.calibration` scaled from
  // options.calibration_width x calibration_height to options.width x height.
  static StatusOr<std::unique_ptr<Synthesizer>> Create(const SynthOptions& options,
                                                       const CameraOptions& camera);

  const SynthOptions& options() const { return options_; }
  const World& world() const { return *world_; }
  const Renderer& renderer() const { return *renderer_; }
  const std::vector<RunPlan>& runs() const { return runs_; }
  const StereoCalibration& calibration() const { return calibration_; }
  const CameraMounting& mounting() const { return mounting_; }
  DatasetCalibration dataset_calibration() const;

  // Frame `frame` of run `run`, rows split over `threads` threads.
  StereoFrame RenderFrame(int run, int frame, int threads = 1) const;
  // A frame at any vehicle pose and hour (preview, benchmarks), with a run's weather and draws.
  StereoFrame RenderAt(const SE3& T_world_vehicle, double hour, double cloudiness,
                       uint64_t run_seed, uint64_t noise_key, int threads = 1) const;

  // The run's rows of transforms_temporal.txt (run 0) or transforms_spatial.txt.
  std::vector<PoseGraphEdge> Edges(int run) const;
  // pose -> UNIX time (ns) of the run's images.
  std::map<int, int64_t> TimestampsNs(int run) const;
  // Rows "pose, latitude, longitude, altitude" of the run's keyframes (a local tangent plane
  // around the latitude of schedule.latitude_deg).
  std::vector<std::vector<double>> Gps(int run) const;

 private:
  Synthesizer() = default;
  SynthOptions options_;
  std::unique_ptr<World> world_;
  std::unique_ptr<Renderer> renderer_;
  std::vector<RunPlan> runs_;
  StereoCalibration calibration_;
  CameraMounting mounting_{SE3()};
};

struct RenderSummary {
  int runs = 0;
  int frames = 0;  // stereo frames written
  double seconds = 0;
  int threads = 0;
  double frames_per_second() const { return seconds > 0 ? frames / seconds : 0; }
};

// Renders every run into `out_dir` in the UTIAS layout (images, depth when
// options.write_depth, transforms, timestamps, gps, calibration.json), on options.threads
// threads (one frame per task), logging progress. `progress` (optional) is called after each
// frame with (done, total).
StatusOr<RenderSummary> RenderDataset(const Synthesizer& synth, const std::string& out_dir,
                                      const std::function<void(int, int)>& progress = nullptr);

// Threads to use for `requested` (0: hardware concurrency, at least 1).
int ResolveThreads(int requested);

}  // namespace noctua::synth

#endif  // NOCTUA_CORE_DATA_SYNTH_SYNTHESIZER_H_
