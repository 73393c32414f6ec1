#include "core/data/synth/synthesizer.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <mutex>
#include <thread>

#include "core/data/image_codec.h"
#include "core/data/synth/random.h"

namespace noctua::synth {
namespace {

// Runs fn(y0, y1) over row bands on `threads` threads.
void ParallelRows(int height, int threads, const std::function<void(int, int)>& fn) {
  if (threads <= 1 || height < 8) {
    fn(0, height);
    return;
  }
  std::atomic<int> next{0};
  const int band = 4;
  std::vector<std::thread> pool;
  for (int t = 0; t < threads; ++t) {
    pool.emplace_back([&] {
      for (int y0 = next.fetch_add(band); y0 < height; y0 = next.fetch_add(band)) {
        fn(y0, std::min(height, y0 + band));
      }
    });
  }
  for (std::thread& th : pool) th.join();
}

}  // namespace

int ResolveThreads(int requested) {
  if (requested > 0) return requested;
  const unsigned hw = std::thread::hardware_concurrency();
  return hw == 0 ? 1 : static_cast<int>(hw);
}

StatusOr<std::unique_ptr<Synthesizer>> Synthesizer::Create(const SynthOptions& options,
                                                           const CameraOptions& camera) {
  NOCTUA_RETURN_IF_ERROR(options.Validate());
  NOCTUA_RETURN_IF_ERROR(camera.Validate().WithContext("camera"));
  std::unique_ptr<Synthesizer> s(new Synthesizer());
  s->options_ = options;
  NOCTUA_ASSIGN_OR_RETURN(s->mounting_, camera.Mounting());
  s->calibration_ =
      camera.calibration.Scaled(static_cast<double>(options.width) / options.calibration_width,
                                static_cast<double>(options.height) / options.calibration_height);
  NOCTUA_RETURN_IF_ERROR(s->calibration_.Validate().WithContext("scaled calibration"));
  const std::vector<double> teach_s = TeachArclengths(options);
  NOCTUA_ASSIGN_OR_RETURN(s->world_, World::Build(options, RequiredRouteLength(options, teach_s)));
  s->runs_ = PlanRuns(options, s->world_->scene().route(), teach_s);
  s->renderer_ = std::make_unique<Renderer>(*s->world_, s->options_, s->calibration_, options.width,
                                            options.height, s->mounting_.T_sv());
  return s;
}

DatasetCalibration Synthesizer::dataset_calibration() const {
  DatasetCalibration c;
  c.width = options_.width;
  c.height = options_.height;
  c.stereo = calibration_;
  c.T_sv.assign(16, 0.0);
  const std::array<double, 16> m = mounting_.T_sv().RowMajor();
  std::copy(m.begin(), m.end(), c.T_sv.begin());
  return c;
}

StereoFrame Synthesizer::RenderAt(const SE3& T_world_vehicle, double hour, double cloudiness,
                                  uint64_t run_seed, uint64_t noise_key, int threads) const {
  StereoFrame f;
  f.environment = MakeEnvironment(options_, hour, cloudiness, run_seed);
  const int w = options_.width, h = options_.height;
  RadianceImage left(w, h), right(w, h);
  f.depth_left = FloatImage(w, h);
  f.depth_right = FloatImage(w, h);
  ParallelRows(h, threads, [&](int y0, int y1) {
    renderer_->RenderRows(T_world_vehicle, f.environment, Eye::kLeft, y0, y1, &left, &f.depth_left);
    renderer_->RenderRows(T_world_vehicle, f.environment, Eye::kRight, y0, y1, &right,
                          &f.depth_right);
  });
  f.exposure = AutoExposure(left, options_.sensor);
  // The camera's velocity: the vehicle drives forward along its x axis.
  const SE3 T_wc = renderer_->CameraPose(T_world_vehicle, Eye::kLeft);
  CameraMotion motion;
  motion.velocity_camera =
      T_wc.rotation().transpose() * (T_world_vehicle.rotation().col(0) * options_.tracking.speed);
  motion.fu = calibration_.fu;
  motion.fv = calibration_.fv;
  motion.cu = calibration_.cu;
  motion.cv = calibration_.cv;
  f.left =
      Develop(left, f.depth_left, f.exposure, &motion, options_.sensor, HashU64(noise_key, 0x4c));
  f.right =
      Develop(right, f.depth_right, f.exposure, &motion, options_.sensor, HashU64(noise_key, 0x52));
  return f;
}

StereoFrame Synthesizer::RenderFrame(int run, int frame, int threads) const {
  const RunPlan& plan = runs_[static_cast<size_t>(run)];
  const Keyframe& k = plan.frames[static_cast<size_t>(frame)];
  return RenderAt(k.T_world_vehicle, k.hour, plan.cloudiness, plan.seed,
                  HashU64(plan.seed, 0x6672616d65ULL, static_cast<uint64_t>(frame)), threads);
}

std::vector<PoseGraphEdge> Synthesizer::Edges(int run) const {
  std::vector<PoseGraphEdge> edges;
  const RunPlan& plan = runs_[static_cast<size_t>(run)];
  if (run == kTeachRun) {
    for (size_t i = 0; i + 1 < plan.frames.size(); ++i) {
      const SE3 T_other_own =
          plan.frames[i + 1].T_world_vehicle.Inverse() * plan.frames[i].T_world_vehicle;
      edges.push_back(MakeEdge(VertexId{0, static_cast<int>(i)},
                               VertexId{0, static_cast<int>(i + 1)}, T_other_own));
    }
    return edges;
  }
  const RunPlan& teach = runs_[0];
  for (size_t j = 0; j < plan.frames.size(); ++j) {
    const Keyframe& k = plan.frames[j];
    const SE3 T_other_own =
        teach.frames[static_cast<size_t>(k.teach_link)].T_world_vehicle.Inverse() *
        k.T_world_vehicle;
    edges.push_back(
        MakeEdge(VertexId{run, static_cast<int>(j)}, VertexId{0, k.teach_link}, T_other_own));
  }
  return edges;
}

std::map<int, int64_t> Synthesizer::TimestampsNs(int run) const {
  std::map<int, int64_t> out;
  const RunPlan& plan = runs_[static_cast<size_t>(run)];
  for (size_t j = 0; j < plan.frames.size(); ++j) {
    out[static_cast<int>(j)] = plan.frames[j].timestamp_us * 1000;
  }
  return out;
}

std::vector<std::vector<double>> Synthesizer::Gps(int run) const {
  std::vector<std::vector<double>> rows;
  const RunPlan& plan = runs_[static_cast<size_t>(run)];
  const double lat0 = options_.schedule.latitude_deg, lon0 = -79.466;  // UTIAS
  const double metres_per_deg = 111320.0;
  for (size_t j = 0; j < plan.frames.size(); ++j) {
    const Eigen::Vector3d& t = plan.frames[j].T_world_vehicle.translation();
    rows.push_back({static_cast<double>(j), lat0 + t.y() / metres_per_deg,
                    lon0 + t.x() / (metres_per_deg * std::cos(lat0 * 3.14159265358979 / 180)),
                    150.0 + t.z()});
  }
  return rows;
}

StatusOr<RenderSummary> RenderDataset(const Synthesizer& synth, const std::string& out_dir,
                                      const std::function<void(int, int)>& progress) {
  const SynthOptions& o = synth.options();
  NOCTUA_ASSIGN_OR_RETURN(UtiasWriter writer,
                          UtiasWriter::Create(out_dir, synth.dataset_calibration()));
  const int threads = ResolveThreads(o.threads);
  const int total = o.runs * o.frames;
  spdlog::info(
      "synth: rendering {} runs x {} frames ({} stereo pairs, {} x {}) into {} on {} "
      "threads",
      o.runs, o.frames, total, o.width, o.height, out_dir, threads);
  const auto start = std::chrono::steady_clock::now();
  std::atomic<int> next{0}, done{0};
  std::atomic<bool> failed{false};
  std::mutex mu;
  Status first_error;
  auto last_log = start;
  auto worker = [&] {
    for (int item = next.fetch_add(1); item < total && !failed; item = next.fetch_add(1)) {
      const int run = item / o.frames, frame = item % o.frames;
      const StereoFrame f = synth.RenderFrame(run, frame, 1);
      const VertexId v{run, frame};
      Status s = writer.WriteStereoPair(v, f.left, f.right, o.png_compression_level);
      if (s.ok() && o.write_depth) s = writer.WriteDepth(v, StereoSide::kLeft, f.depth_left);
      if (s.ok() && o.write_depth) s = writer.WriteDepth(v, StereoSide::kRight, f.depth_right);
      if (!s.ok()) {
        std::lock_guard<std::mutex> lock(mu);
        if (first_error.ok()) first_error = s;
        failed = true;
        return;
      }
      const int n = done.fetch_add(1) + 1;
      if (progress) progress(n, total);
      std::lock_guard<std::mutex> lock(mu);
      const auto now = std::chrono::steady_clock::now();
      if (now - last_log > std::chrono::seconds(10) || n == total) {
        last_log = now;
        const double secs = std::chrono::duration<double>(now - start).count();
        const double rate = n / std::max(secs, 1e-9);
        spdlog::info("synth: {}/{} frames ({:.1f}%), {:.2f} frames/s, about {:.0f} s left", n,
                     total, 100.0 * n / total, rate, (total - n) / std::max(rate, 1e-9));
      }
    }
  };
  std::vector<std::thread> pool;
  for (int t = 0; t < threads; ++t) pool.emplace_back(worker);
  for (std::thread& th : pool) th.join();
  if (!first_error.ok()) return first_error;
  for (int run = 0; run < o.runs; ++run) {
    NOCTUA_RETURN_IF_ERROR(writer.WriteRunFiles(run, synth.Edges(run), synth.TimestampsNs(run)));
    NOCTUA_RETURN_IF_ERROR(writer.WriteGps(run, synth.Gps(run)));
  }
  RenderSummary summary;
  summary.runs = o.runs;
  summary.frames = total;
  summary.threads = threads;
  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  spdlog::info("synth: wrote {} stereo frames in {:.1f} s ({:.2f} frames/s)", total,
               summary.seconds, summary.frames_per_second());
  return summary;
}

}  // namespace noctua::synth
