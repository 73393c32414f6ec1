#include "core/data/synth/classical_check.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <functional>
#include <map>
#include <mutex>
#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>
#include <thread>

#include "core/data/disparity.h"

namespace noctua::synth {
namespace {

// Keypoints with usable stereo depth: descriptors and 3D points (left camera frame).
struct StereoFeatures {
  cv::Mat descriptors;  // one row per kept keypoint
  std::vector<Eigen::Vector3d> points;
};

StatusOr<StereoFeatures> Extract(const StereoFrame& frame, const StereoCamera& camera,
                                 const ClassicalCheckOptions& o) {
  NOCTUA_ASSIGN_OR_RETURN(FloatImage disparity, ComputeDisparity(frame.left, frame.right, o.sgbm));
  const Image grey = ToGrey(frame.left);
  StereoFeatures out;
  try {
    cv::Mat img(grey.height(), grey.width(), CV_8UC1, const_cast<uint8_t*>(grey.data()));
    cv::Ptr<cv::SIFT> sift = cv::SIFT::create(o.sift_features);
    std::vector<cv::KeyPoint> keypoints;
    cv::Mat descriptors;
    sift->detectAndCompute(img, cv::noArray(), keypoints, descriptors);
    for (size_t i = 0; i < keypoints.size(); ++i) {
      const int u =
          std::clamp(static_cast<int>(std::lround(keypoints[i].pt.x)), 0, disparity.width() - 1);
      const int v =
          std::clamp(static_cast<int>(std::lround(keypoints[i].pt.y)), 0, disparity.height() - 1);
      const double d = disparity.at(u, v);
      if (d <= o.sgbm.min_value * 1.5 || !camera.IsValidDisparity(d)) continue;
      out.points.push_back(camera.BackProject(keypoints[i].pt.x, keypoints[i].pt.y, d));
      out.descriptors.push_back(descriptors.row(static_cast<int>(i)));
    }
  } catch (const cv::Exception& e) {
    return InternalError(std::string("SIFT: ") + e.what());
  }
  return out;
}

}  // namespace

const char* LightConditionName(LightCondition c) {
  switch (c) {
    case LightCondition::kDay:
      return "day";
    case LightCondition::kTwilight:
      return "twilight";
    case LightCondition::kNight:
      return "night";
    case LightCondition::kDeepNight:
      return "deep night";
  }
  return "?";
}

LightCondition ClassifyLight(double e, double hour_of_day) {
  if (e > 0) return LightCondition::kDay;
  if (e > -12) return LightCondition::kTwilight;
  return hour_of_day < 12 ? LightCondition::kDeepNight : LightCondition::kNight;
}

StatusOr<ClassicalCheckReport> RunClassicalCheck(const Synthesizer& synth,
                                                 const ClassicalCheckOptions& o) {
  if (o.pairs_per_run < 1) return InvalidArgumentError("pairs_per_run: must be >= 1");
  NOCTUA_RETURN_IF_ERROR(o.ransac.Validate());
  NOCTUA_RETURN_IF_ERROR(o.sgbm.Validate());
  NOCTUA_ASSIGN_OR_RETURN(StereoCamera camera, StereoCamera::Create(synth.calibration()));
  const int runs = static_cast<int>(synth.runs().size());
  if (runs < 2) return InvalidArgumentError("classical check: needs at least one repeat run");
  const int frames = static_cast<int>(synth.runs()[0].frames.size());
  const int per_run = std::min(o.pairs_per_run, frames);
  const int threads = ResolveThreads(o.threads);
  cv::setNumThreads(1);

  // The pairs: evenly spaced repeat keyframes of every repeat run, with their teach links.
  struct Pair {
    int run, frame, teach;
  };
  std::vector<Pair> pairs;
  std::map<int, size_t> teach_index;  // teach frame -> slot
  for (int r = 1; r < runs; ++r) {
    const std::vector<PoseGraphEdge> edges = synth.Edges(r);
    for (int i = 0; i < per_run; ++i) {
      const int j = static_cast<int>((frames - 1) * (i + 0.5) / per_run);
      const int k = edges[static_cast<size_t>(j)].other.pose;
      pairs.push_back({r, j, k});
      teach_index.emplace(k, 0);
    }
  }
  std::vector<int> teach_frames;
  for (auto& [k, slot] : teach_index) {
    slot = teach_frames.size();
    teach_frames.push_back(k);
  }

  // Teach features first, then the pairs, each list spread over the threads.
  std::vector<StereoFeatures> teach_features(teach_frames.size());
  std::mutex mu;
  Status error;
  auto parallel = [&](size_t n, const std::function<Status(size_t)>& fn) {
    std::atomic<size_t> next{0};
    std::vector<std::thread> pool;
    for (int t = 0; t < threads; ++t) {
      pool.emplace_back([&] {
        for (size_t i = next.fetch_add(1); i < n; i = next.fetch_add(1)) {
          Status s = fn(i);
          if (!s.ok()) {
            std::lock_guard<std::mutex> lock(mu);
            if (error.ok()) error = s;
          }
        }
      });
    }
    for (std::thread& th : pool) th.join();
  };
  spdlog::info("synth-check: {} teach frames, {} pairs over {} repeat runs, {} threads",
               teach_frames.size(), pairs.size(), runs - 1, threads);
  parallel(teach_frames.size(), [&](size_t i) -> Status {
    const StereoFrame f = synth.RenderFrame(0, teach_frames[i]);
    NOCTUA_ASSIGN_OR_RETURN(teach_features[i], Extract(f, camera, o));
    return Status::Ok();
  });
  NOCTUA_RETURN_IF_ERROR(error);

  struct PairResult {
    bool localized = false;
    PathError error;
    int inliers = 0;
    int matches = 0;
  };
  std::vector<PairResult> results(pairs.size());
  std::atomic<int> done{0};
  parallel(pairs.size(), [&](size_t i) -> Status {
    const Pair& p = pairs[i];
    const StereoFrame f = synth.RenderFrame(p.run, p.frame);
    NOCTUA_ASSIGN_OR_RETURN(StereoFeatures target, Extract(f, camera, o));
    const StereoFeatures& source = teach_features[teach_index.at(p.teach)];
    PairResult& res = results[i];
    std::vector<std::pair<int, int>> matches;
    try {
      if (!source.descriptors.empty() && target.descriptors.rows >= 2 &&
          source.descriptors.rows >= 2) {
        cv::BFMatcher matcher(cv::NORM_L2);
        std::vector<std::vector<cv::DMatch>> knn;
        matcher.knnMatch(source.descriptors, target.descriptors, knn, 2);
        for (const auto& m : knn) {
          if (m.size() == 2 && m[0].distance < o.ratio * m[1].distance) {
            matches.emplace_back(m[0].queryIdx, m[0].trainIdx);
          }
        }
      }
    } catch (const cv::Exception& e) {
      return InternalError(std::string("matching: ") + e.what());
    }
    res.matches = static_cast<int>(matches.size());
    Eigen::Matrix3Xd src(3, matches.size()), tgt(3, matches.size());
    for (size_t m = 0; m < matches.size(); ++m) {
      src.col(static_cast<Eigen::Index>(m)) = source.points[static_cast<size_t>(matches[m].first)];
      tgt.col(static_cast<Eigen::Index>(m)) = target.points[static_cast<size_t>(matches[m].second)];
    }
    RansacOptions ro = o.ransac;
    ro.seed = static_cast<int64_t>(i);
    NOCTUA_ASSIGN_OR_RETURN(
        RansacResult r,
        RunRansac(src, tgt, Eigen::VectorXd::Ones(static_cast<Eigen::Index>(matches.size())), ro,
                  &camera.calibration()));
    res.inliers = r.num_inliers;
    if (r.ok()) {
      // Truth from the edge as written: T_(0,k)_(r,j), inverted to target <- source.
      const PoseGraphEdge edge = synth.Edges(p.run)[static_cast<size_t>(p.frame)];
      const VehicleRelativePose truth(edge.T_other_own().Inverse());
      res.localized = true;
      res.error = ComputePathError(synth.mounting().ToVehicle(RelativePose(r.T)), truth);
    }
    const int n = done.fetch_add(1) + 1;
    if (n % 50 == 0) spdlog::info("synth-check: {}/{} pairs", n, pairs.size());
    return Status::Ok();
  });
  NOCTUA_RETURN_IF_ERROR(error);

  ClassicalCheckReport report;
  PathErrorAccumulator by_condition[4] = {
      PathErrorAccumulator(o.criterion), PathErrorAccumulator(o.criterion),
      PathErrorAccumulator(o.criterion), PathErrorAccumulator(o.criterion)};
  for (int r = 1; r < runs; ++r) {
    RunCheck rc;
    rc.run = r;
    const RunPlan& plan = synth.runs()[static_cast<size_t>(r)];
    rc.hour = std::fmod(plan.start_hour, 24.0);
    const Keyframe& mid = plan.frames[plan.frames.size() / 2];
    rc.sun_elevation_deg =
        MakeEnvironment(synth.options(), mid.hour, plan.cloudiness, plan.seed).sun_elevation_deg;
    rc.condition = ClassifyLight(rc.sun_elevation_deg, std::fmod(mid.hour, 24.0));
    PathErrorAccumulator acc(o.criterion);
    double matches = 0;
    for (size_t i = 0; i < pairs.size(); ++i) {
      if (pairs[i].run != r) continue;
      const PairResult& res = results[i];
      matches += res.matches;
      PathErrorAccumulator& cond = by_condition[static_cast<int>(rc.condition)];
      if (res.localized) {
        acc.AddLocalized(res.error, res.inliers);
        cond.AddLocalized(res.error, res.inliers);
      } else {
        acc.AddFailure(res.inliers);
        cond.AddFailure(res.inliers);
      }
    }
    rc.summary = acc.Summary();
    rc.mean_matches = matches / per_run;
    report.runs.push_back(rc);
  }
  for (int c = 0; c < 4; ++c) report.by_condition[c] = by_condition[c].Summary();
  return report;
}

std::string ClassicalCheckReport::Table() const {
  std::string t;
  t += "| run | hour | sun elev. (deg) | light | pairs | matches | inliers | success | "
       "RMS dx (m) | RMS dy (m) | RMS dyaw (deg) |\n";
  t += "|---:|---:|---:|:---|---:|---:|---:|---:|---:|---:|---:|\n";
  for (const RunCheck& r : runs) {
    const PathErrorSummary& s = r.summary;
    t += fmt::format(
        "| {} | {:05.2f} | {:.1f} | {} | {} | {:.0f} | {:.1f} | {:.0f}% | {:.3f} | "
        "{:.3f} | {:.2f} |\n",
        r.run, r.hour, r.sun_elevation_deg, LightConditionName(r.condition), s.pairs,
        r.mean_matches, s.mean_inliers, 100 * s.success_rate, s.rms_dx, s.rms_dy, s.rms_dtheta_deg);
  }
  t += "\n| light (teach: day) | pairs | success | mean inliers | localized |\n";
  t += "|:---|---:|---:|---:|---:|\n";
  for (int c = 0; c < 4; ++c) {
    const PathErrorSummary& s = by_condition[c];
    if (s.pairs == 0) continue;
    t += fmt::format("| {} | {} | {:.1f}% | {:.1f} | {} |\n",
                     LightConditionName(static_cast<LightCondition>(c)), s.pairs,
                     100 * s.success_rate, s.mean_inliers, s.localized);
  }
  return t;
}

}  // namespace noctua::synth
