// stereo_bench: dense stereo disparity, OpenCV StereoSGBM on the CPU (ComputeDisparity, the
// data pipeline's) against the ATen block matcher (BlockMatchDisparity) on --device: latency
// (p50 / p99 over --reps after --warmup) and accuracy against true depth.
//
// Pairs: by default one rendered street frame per --sizes entry (the synth renderer, with true
// depth); with --data DIR, --frames vertices of run --run of a dataset in the UTIAS layout at
// its own size instead (accuracy only where depth/left exists). The block matcher is timed
// twice: on device-resident float images ("block"), and from 8-bit host images to a host result
// ("block+copy": upload, convert, match, download), what a service pays per live pair.
//
//   stereo_bench [--device cpu|cuda:0] [--sizes 512x384,128x96] [--reps 50] [--warmup 5]
//                [--data DIR [--run 0] [--frames 4]] [--hour H] [--json out.json]
//                [--block-size 9] [--num-disparities 48] [--uniqueness 15] [--texture 2]
//                [--lr-max-diff 1] [--support-window 15] [--min-support 0.2]
//                [--dump DIR]   (each size's first pair, both disparity maps and the truth as
//                                PNG and PFM)
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <ATen/ATen.h>
#include <ATen/Parallel.h>
#include <CLI/CLI.hpp>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "core/data/disparity.h"
#include "core/data/image.h"
#include "core/data/image_codec.h"
#include "core/data/synth/synthesizer.h"
#include "core/data/utias_layout.h"
#include "core/geometry/camera_options.h"
#include "core/models/block_matching.h"
#include "core/models/device_sync.h"
#include "core/util/files.h"

namespace noctua {
namespace {

using Clock = std::chrono::steady_clock;

void Sync(const at::Device& d) { SynchronizeDevice(d); }

struct Pair {
  std::string name;  // "rendered" or the vertex
  Image left, right;
  FloatImage depth;  // empty: no truth
  StereoCalibration calibration;
};

struct Latency {
  double p50_ms = 0, p99_ms = 0, mean_ms = 0;
};

// Runs f warmup + reps times (device synchronised around each call), timing the last reps.
Latency Time(const at::Device& device, int warmup, int reps, const std::function<void()>& f) {
  for (int i = 0; i < warmup; ++i) f();
  Sync(device);
  std::vector<double> ms;
  for (int i = 0; i < reps; ++i) {
    const auto t0 = Clock::now();
    f();
    Sync(device);
    ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
  }
  std::sort(ms.begin(), ms.end());
  Latency l;
  auto rank = [&](double q) {
    const size_t i = static_cast<size_t>(std::ceil(q * static_cast<double>(ms.size()))) - 1;
    return ms[std::min(ms.size() - 1, i)];
  };
  l.p50_ms = rank(0.50);
  l.p99_ms = rank(0.99);
  for (double v : ms) l.mean_ms += v / static_cast<double>(ms.size());
  return l;
}

at::Tensor HostGrey(const Image& image) {
  const Image g = ToGrey(image);
  return at::from_blob(const_cast<uint8_t*>(g.data()), {1, 1, g.height(), g.width()}, at::kByte)
      .clone();
}

FloatImage ToFloatImage(const at::Tensor& d) {
  const at::Tensor c = d.to(at::kCPU).contiguous();
  FloatImage out(static_cast<int>(c.size(-1)), static_cast<int>(c.size(-2)));
  std::copy(c.data_ptr<float>(), c.data_ptr<float>() + c.numel(), out.data());
  return out;
}

StatusOr<std::vector<Pair>> RenderedPairs(const std::vector<std::pair<int, int>>& sizes,
                                          double hour) {
  std::vector<Pair> pairs;
  for (const auto& [w, h] : sizes) {
    SynthOptions so;
    so.runs = 1;
    so.frames = 4;
    so.width = w;
    so.height = h;
    so.threads = 0;
    so.route.extension = 80;
    NOCTUA_ASSIGN_OR_RETURN(std::unique_ptr<synth::Synthesizer> s,
                            synth::Synthesizer::Create(so, CameraOptions()));
    const synth::RunPlan& run = s->runs()[0];
    const synth::Keyframe& k = run.frames[2];
    const synth::StereoFrame f =
        hour < 0 ? s->RenderFrame(0, 2, so.threads)
                 : s->RenderAt(k.T_world_vehicle, hour, run.cloudiness, run.seed, 2, so.threads);
    pairs.push_back({fmt::format("rendered {:.1f}h", hour < 0 ? k.hour : hour), f.left, f.right,
                     f.depth_left, s->calibration()});
  }
  return pairs;
}

StatusOr<std::vector<Pair>> DatasetPairs(const std::string& root, int run_id, int frames) {
  UtiasReadOptions ro;
  ro.runs = {run_id};
  NOCTUA_ASSIGN_OR_RETURN(UtiasDataset ds, ReadUtiasDataset(root, ro));
  const RunData* run = ds.FindRun(run_id);
  if (run == nullptr || run->poses.empty()) {
    return NotFoundError(fmt::format("{}: no run {} with vertices", root, run_id));
  }
  std::vector<Pair> pairs;
  const size_t n = std::min<size_t>(run->poses.size(), static_cast<size_t>(std::max(1, frames)));
  for (size_t i = 0; i < n; ++i) {
    // Spread over the run.
    const VertexId v{run_id, run->poses[i * run->poses.size() / n]};
    Pair p;
    p.name = ToString(v);
    NOCTUA_ASSIGN_OR_RETURN(p.left, ReadImageFile(ds.layout.ImagePath(v, StereoSide::kLeft)));
    NOCTUA_ASSIGN_OR_RETURN(p.right, ReadImageFile(ds.layout.ImagePath(v, StereoSide::kRight)));
    const std::string depth = ds.layout.DepthPath(v, StereoSide::kLeft);
    if (PathExists(depth)) {
      NOCTUA_ASSIGN_OR_RETURN(p.depth, ReadDepthFile(depth, p.left.width(), p.left.height()));
    }
    p.calibration = ds.calibration.stereo;
    pairs.push_back(std::move(p));
  }
  return pairs;
}

nlohmann::json Accuracy(const FloatImage& d, const Pair& p, const SgbmOptions& range,
                        DisparityErrorStats* total) {
  if (p.depth.empty()) return nullptr;
  StatusOr<DisparityErrorStats> s =
      CompareDisparity(d, p.depth, p.calibration.fu, p.calibration.baseline, range);
  if (!s.ok()) return {{"error", s.status().ToString()}};
  total->Add(*s);
  return {{"density", s->density()},
          {"mean_abs", s->mean_abs()},
          {"median_abs", s->median_abs()},
          {"over_1px", s->fraction_over_1px()},
          {"over_3px", s->fraction_over_3px()}};
}

// Disparity as grey (4 levels per pixel of disparity; invalid: black); with `truth`, red where
// the estimate is off by more than 1 px.
Image DisparityPicture(const FloatImage& d, const FloatImage* depth, const StereoCalibration& c) {
  Image out(d.width(), d.height(), 3);
  for (int y = 0; y < d.height(); ++y) {
    for (int x = 0; x < d.width(); ++x) {
      const float v = d.at(x, y);
      const uint8_t g = v > 1e-3f ? static_cast<uint8_t>(std::clamp(4.0f * v, 8.0f, 255.0f)) : 0;
      for (int ch = 0; ch < 3; ++ch) out.at(x, y, ch) = g;
      if (depth != nullptr && g > 0 && std::isfinite(depth->at(x, y))) {
        const double truth = c.fu * c.baseline / depth->at(x, y);
        if (std::fabs(v - truth) > 1) out.at(x, y, 0) = 255;
      }
    }
  }
  return out;
}

Status Dump(const std::string& dir, const std::string& size, const Pair& p, const FloatImage& sgbm,
            const FloatImage& block) {
  NOCTUA_RETURN_IF_ERROR(MakeDirectories(dir));
  const FloatImage* depth = p.depth.empty() ? nullptr : &p.depth;
  NOCTUA_RETURN_IF_ERROR(WriteImageFile(dir + "/" + size + "_left.png", p.left));
  NOCTUA_RETURN_IF_ERROR(WriteImageFile(dir + "/" + size + "_right.png", p.right));
  NOCTUA_RETURN_IF_ERROR(
      WriteImageFile(dir + "/" + size + "_sgbm.png", DisparityPicture(sgbm, depth, p.calibration)));
  NOCTUA_RETURN_IF_ERROR(WriteImageFile(dir + "/" + size + "_block.png",
                                        DisparityPicture(block, depth, p.calibration)));
  NOCTUA_RETURN_IF_ERROR(WriteFloatImageFile(dir + "/" + size + "_sgbm.pfm", sgbm));
  NOCTUA_RETURN_IF_ERROR(WriteFloatImageFile(dir + "/" + size + "_block.pfm", block));
  if (depth != nullptr) {
    NOCTUA_RETURN_IF_ERROR(WriteFloatImageFile(dir + "/" + size + "_depth.pfm", *depth));
    FloatImage truth(depth->width(), depth->height());
    for (size_t i = 0; i < truth.size(); ++i) {
      const float z = depth->data()[i];
      truth.data()[i] = std::isfinite(z)
                            ? static_cast<float>(p.calibration.fu * p.calibration.baseline / z)
                            : 0.0f;
    }
    NOCTUA_RETURN_IF_ERROR(WriteImageFile(dir + "/" + size + "_truth.png",
                                          DisparityPicture(truth, nullptr, p.calibration)));
  }
  return Status::Ok();
}

nlohmann::json StatsJson(const DisparityErrorStats& s) {
  if (s.truth_pixels == 0) return nullptr;
  return {{"density", s.density()},
          {"mean_abs", s.mean_abs()},
          {"median_abs", s.median_abs()},
          {"over_1px", s.fraction_over_1px()},
          {"over_3px", s.fraction_over_3px()},
          {"truth_pixels", s.truth_pixels}};
}

void PrintRow(const std::string& size, const std::string& method, const Latency* l,
              const DisparityErrorStats& s) {
  std::string acc = "      -        -        -        -";
  if (s.truth_pixels > 0) {
    acc = fmt::format("{:7.3f}  {:7.3f}  {:7.3f}  {:7.3f}", s.density(), s.mean_abs(),
                      s.median_abs(), s.fraction_over_3px());
  }
  const std::string lat =
      l ? fmt::format("{:8.2f} {:8.2f}", l->p50_ms, l->p99_ms) : std::string(17, ' ');
  std::printf("%-9s %-18s %s  %s\n", size.c_str(), method.c_str(), lat.c_str(), acc.c_str());
}

int Run(const std::string& device_name, const std::string& sizes_arg, int reps, int warmup,
        const std::string& data, int run_id, int frames, double hour, const std::string& json_out,
        const std::string& dump, const BlockMatchingOptions& bm) {
  if (Status s = bm.Validate(); !s.ok()) {
    std::fprintf(stderr, "stereo_bench: %s\n", s.ToString().c_str());
    return 2;
  }
  const at::Device device(device_name);
  SgbmOptions sgbm;
  sgbm.num_disparities = bm.num_disparities;
  sgbm.min_disparity = bm.min_disparity;
  if (Status s = sgbm.Validate(); !s.ok()) {
    std::fprintf(stderr, "stereo_bench: SGBM needs %s\n", s.ToString().c_str());
    return 2;
  }

  std::vector<std::pair<int, int>> sizes;
  for (size_t start = 0; start <= sizes_arg.size();) {
    size_t end = sizes_arg.find(',', start);
    if (end == std::string::npos) end = sizes_arg.size();
    const std::string item = sizes_arg.substr(start, end - start);
    start = end + 1;
    int w = 0, h = 0;
    if (std::sscanf(item.c_str(), "%dx%d", &w, &h) != 2 || w <= 0 || h <= 0) {
      std::fprintf(stderr, "stereo_bench: --sizes: expected WxH items, got '%s'\n", item.c_str());
      return 2;
    }
    sizes.emplace_back(w, h);
  }
  StatusOr<std::vector<Pair>> all =
      data.empty() ? RenderedPairs(sizes, hour) : DatasetPairs(data, run_id, frames);
  if (!all.ok()) {
    std::fprintf(stderr, "stereo_bench: %s\n", all.status().ToString().c_str());
    return 1;
  }
  // Group the pairs by size: timing on the first of each size, accuracy over all.
  std::vector<std::vector<const Pair*>> groups;
  for (const Pair& p : *all) {
    auto it = std::find_if(groups.begin(), groups.end(), [&](const auto& g) {
      return g[0]->left.width() == p.left.width() && g[0]->left.height() == p.left.height();
    });
    if (it == groups.end()) {
      groups.push_back({&p});
    } else {
      it->push_back(&p);
    }
  }

  nlohmann::json out;
  out["device"] = device_name;
  out["intra_op_threads"] = at::get_num_threads();
  out["reps"] = reps;
  out["warmup"] = warmup;
  out["block_matching"] = {{"num_disparities", bm.num_disparities},
                           {"block_size", bm.block_size},
                           {"uniqueness_ratio", bm.uniqueness_ratio},
                           {"lr_max_diff", bm.lr_max_diff},
                           {"texture_threshold", bm.texture_threshold},
                           {"support_window", bm.support_window},
                           {"min_support", bm.min_support}};
  std::printf(
      "stereo_bench: block matcher on %s, SGBM on the CPU; %d intra-op threads; %d reps "
      "after %d warm-up; pairs: %s\n",
      device_name.c_str(), at::get_num_threads(), reps, warmup,
      data.empty() ? "rendered" : data.c_str());
  std::printf("%-9s %-18s %8s %8s  %7s  %7s  %7s  %7s\n", "size", "method", "p50 ms", "p99 ms",
              "density", "mean|e|", "med|e|", ">3px");
  for (const auto& group : groups) {
    const Pair& first = *group[0];
    const std::string size = fmt::format("{}x{}", first.left.width(), first.left.height());
    const at::Tensor host_l = HostGrey(first.left), host_r = HostGrey(first.right);
    const at::Tensor dev_l = host_l.to(device).to(at::kFloat);
    const at::Tensor dev_r = host_r.to(device).to(at::kFloat);
    Status failure = Status::Ok();

    const Latency t_sgbm = Time(at::kCPU, warmup, reps, [&] {
      StatusOr<FloatImage> d = ComputeDisparity(first.left, first.right, sgbm);
      if (!d.ok()) failure = d.status();
    });
    const Latency t_bm = Time(device, warmup, reps, [&] {
      StatusOr<at::Tensor> d = BlockMatchDisparity(dev_l, dev_r, bm);
      if (!d.ok()) failure = d.status();
    });
    const Latency t_copy = Time(device, warmup, reps, [&] {
      StatusOr<at::Tensor> d = BlockMatchDisparity(host_l.to(device).to(at::kFloat),
                                                   host_r.to(device).to(at::kFloat), bm);
      if (!d.ok()) {
        failure = d.status();
      } else {
        at::Tensor host = d->to(at::kCPU);
      }
    });
    if (!failure.ok()) {
      std::fprintf(stderr, "stereo_bench: %s\n", failure.ToString().c_str());
      return 1;
    }
    DisparityErrorStats acc_sgbm, acc_bm;
    nlohmann::json per_pair = nlohmann::json::array();
    for (const Pair* p : group) {
      StatusOr<FloatImage> ds = ComputeDisparity(p->left, p->right, sgbm);
      StatusOr<at::Tensor> db =
          BlockMatchDisparity(HostGrey(p->left).to(device).to(at::kFloat),
                              HostGrey(p->right).to(device).to(at::kFloat), bm);
      if (!ds.ok() || !db.ok()) {
        std::fprintf(stderr, "stereo_bench: %s\n",
                     (!ds.ok() ? ds.status() : db.status()).ToString().c_str());
        return 1;
      }
      const FloatImage block = ToFloatImage((*db)[0]);
      per_pair.push_back({{"pair", p->name},
                          {"sgbm", Accuracy(*ds, *p, sgbm, &acc_sgbm)},
                          {"block", Accuracy(block, *p, sgbm, &acc_bm)}});
      if (!dump.empty() && p == group[0]) {
        if (Status s = Dump(dump, size, *p, *ds, block); !s.ok()) {
          std::fprintf(stderr, "stereo_bench: %s\n", s.ToString().c_str());
          return 1;
        }
      }
    }
    PrintRow(size, "sgbm (cpu)", &t_sgbm, acc_sgbm);
    PrintRow(size, "block (" + device_name + ")", &t_bm, acc_bm);
    PrintRow(size, "block+copy", &t_copy, DisparityErrorStats{});
    auto lat = [](const Latency& l) {
      return nlohmann::json{{"p50_ms", l.p50_ms}, {"p99_ms", l.p99_ms}, {"mean_ms", l.mean_ms}};
    };
    out["sizes"].push_back(
        {{"size", size},
         {"pairs", per_pair},
         {"sgbm_cpu", {{"latency", lat(t_sgbm)}, {"accuracy", StatsJson(acc_sgbm)}}},
         {"block", {{"latency", lat(t_bm)}, {"accuracy", StatsJson(acc_bm)}}},
         {"block_with_copy", {{"latency", lat(t_copy)}}}});
  }
  if (!json_out.empty()) {
    if (Status s = WriteFileAtomic(json_out, out.dump(2)); !s.ok()) {
      std::fprintf(stderr, "stereo_bench: %s\n", s.ToString().c_str());
      return 1;
    }
  }
  return 0;
}

}  // namespace
}  // namespace noctua

int main(int argc, char** argv) {
  CLI::App app{"stereo_bench: StereoSGBM (CPU) against the ATen block matcher (any device)"};
  std::string device = "cpu", sizes = "512x384,128x96", data, json, dump;
  int reps = 50, warmup = 5, run = 0, frames = 4;
  double hour = -1;
  noctua::BlockMatchingOptions bm;
  app.add_option("--device", device, "Device of the block matcher (cpu, cuda:0)")
      ->capture_default_str();
  app.add_option("--sizes", sizes, "Rendered pair sizes, WxH comma-separated")
      ->capture_default_str();
  app.add_option("--reps", reps, "Timed repetitions")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_option("--warmup", warmup, "Untimed repetitions first")->capture_default_str();
  app.add_option("--data", data, "Dataset root (UTIAS layout) instead of rendered pairs");
  app.add_option("--run", run, "Run of --data")->capture_default_str();
  app.add_option("--frames", frames, "Vertices of --data for the accuracy (timing: the first)")
      ->capture_default_str();
  app.add_option("--hour", hour, "Rendered pairs: local solar hour (< 0: the teach run's)")
      ->capture_default_str();
  app.add_option("--json", json, "Write the results as JSON to this file");
  app.add_option("--dump", dump, "Write each size's first pair and disparity maps here (PNG)");
  app.add_option("--block-size", bm.block_size, "Block matcher window")->capture_default_str();
  app.add_option("--num-disparities", bm.num_disparities, "Search range of both (multiple of 16)")
      ->capture_default_str();
  app.add_option("--uniqueness", bm.uniqueness_ratio, "Block matcher uniqueness ratio (%)")
      ->capture_default_str();
  app.add_option("--texture", bm.texture_threshold, "Block matcher texture threshold")
      ->capture_default_str();
  app.add_option("--lr-max-diff", bm.lr_max_diff, "Block matcher left-right check (< 0: off)")
      ->capture_default_str();
  app.add_option("--support-window", bm.support_window,
                 "Block matcher neighbourhood support window (0: off)")
      ->capture_default_str();
  app.add_option("--min-support", bm.min_support, "Block matcher least support fraction")
      ->capture_default_str();
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  return noctua::Run(device, sizes, reps, warmup, data, run, frames, hour, json, dump, bm);
}
