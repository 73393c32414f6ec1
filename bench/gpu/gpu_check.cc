// gpu_check: CPU-vs-GPU agreement and GPU speed of the learning pipeline, in one run
// (docs/gpu.md). On a rendered dataset:
//   parity  for every learned method: the same networks (same seed) on the CPU and on the
//           device, one training step's forward + backward on the same batch: every loss
//           term and every gradient compared (relative to the largest gradient);
//   infer   the joint model's InferPairs (matching, stereo, RANSAC, pose) on both devices;
//   speed   the training step (forward, backward, Adam) of each --speed-methods mode on the
//           device: pairs/s and peak memory, with the chunked dense matcher (and the naive one
//           with --naive-matcher);
//   matmul  a bf16 8192^3 matrix product: the card's measured peak, for comparison;
//   loader  (--loader-workers) the data loader alone, no disparity cache (PNG decoding and
//           SGBM for every pair), with each number of worker threads: pairs/s it can feed,
//           against the pairs/s the training step consumes.
// Writes one JSON object (--json) and a readable summary on stdout. Also writes an untrained
// joint checkpoint (--write-checkpoint) for serving benchmarks.
//
//   gpu_check --data DIR --manifest FILE [--device cuda:0] [--batch 2] [--steps 10]
//             [--json out.json] [--write-checkpoint joint.ckpt] [--config cfg] [--set k=v]
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <ATen/ATen.h>
#include <CLI/CLI.hpp>
#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>
#include <torch/utils.h>
#ifdef NOCTUA_TORCH_CUDA
#include <c10/cuda/CUDACachingAllocator.h>
#endif

#include "core/config/command_line.h"
#include "core/data/loader.h"
#include "core/data/manifest.h"
#include "core/data/utias_layout.h"
#include "core/inference/checkpoint.h"
#include "core/inference/model_bundle.h"
#include "core/inference/pair_inference.h"
#include "core/models/device_sync.h"
#include "core/models/method_registry.h"
#include "core/train/training_step.h"
#include "core/util/files.h"

namespace noctua {
namespace {

using Clock = std::chrono::steady_clock;

void Sync(const at::Device& d) { SynchronizeDevice(d); }

void ResetPeak(const at::Device& d) {
#ifdef NOCTUA_TORCH_CUDA
  if (d.is_cuda()) c10::cuda::CUDACachingAllocator::resetPeakStats(std::max<int>(0, d.index()));
#else
  (void)d;
#endif
}

double PeakMiB(const at::Device& d) {
#ifdef NOCTUA_TORCH_CUDA
  if (d.is_cuda()) {
    const auto stats = c10::cuda::CUDACachingAllocator::getDeviceStats(std::max<int>(0, d.index()));
    return static_cast<double>(stats.allocated_bytes[0].peak) / (1024.0 * 1024.0);
  }
#else
  (void)d;
#endif
  return -1;
}

struct StepResult {
  StepLosses losses;
  std::vector<at::Tensor> grads;  // on the CPU, float64
};

StatusOr<StepResult> OneStep(Method method, const NoctuaConfig& config, const at::Device& device,
                             const PairBatch& batch, uint64_t seed) {
  NOCTUA_ASSIGN_OR_RETURN(ModelBundle bundle,
                          CreateModelBundle(method, config, device, /*for_training=*/true, seed));
  NOCTUA_ASSIGN_OR_RETURN(std::unique_ptr<StageTrainer> trainer,
                          StageTrainer::Create(&bundle, 0, config));
  trainer->ZeroGrad();
  StepResult r;
  NOCTUA_ASSIGN_OR_RETURN(r.losses, trainer->ForwardBackward(batch, /*pose_enabled=*/true));
  for (const at::Tensor& p : trainer->parameters()) {
    r.grads.push_back(p.grad().defined() ? p.grad().to(at::kCPU, at::kDouble)
                                         : at::zeros(p.sizes(), at::kDouble));
  }
  return r;
}

nlohmann::json Parity(Method method, const NoctuaConfig& config, const at::Device& device,
                      const PairBatch& batch) {
  nlohmann::json j = {{"method", std::string(MethodName(method))}};
  StatusOr<StepResult> cpu = OneStep(method, config, at::kCPU, batch, 5);
  StatusOr<StepResult> dev = OneStep(method, config, device, batch, 5);
  if (!cpu.ok() || !dev.ok()) {
    j["error"] = (!cpu.ok() ? cpu.status() : dev.status()).ToString();
    return j;
  }
  double worst_term = 0;
  for (const auto& [name, v] : cpu->losses.terms) {
    const auto it = dev->losses.terms.find(name);
    const double d = it == dev->losses.terms.end() ? INFINITY : std::abs(it->second - v);
    const double rel = d / std::max(1e-12, std::abs(v));
    j["terms"][name] = {{"cpu", v}, {"device", it == dev->losses.terms.end() ? NAN : it->second},
                        {"rel_diff", rel}};
    worst_term = std::max(worst_term, rel);
  }
  double max_grad = 0, max_diff = 0;
  for (size_t i = 0; i < cpu->grads.size(); ++i) {
    max_grad = std::max(max_grad, cpu->grads[i].abs().max().item<double>());
    max_diff = std::max(max_diff, (cpu->grads[i] - dev->grads[i]).abs().max().item<double>());
  }
  j["usable_pairs"] = {cpu->losses.usable_pairs, dev->losses.usable_pairs};
  j["worst_loss_rel_diff"] = worst_term;
  j["grad_max_abs"] = max_grad;
  j["grad_max_abs_diff"] = max_diff;
  j["grad_rel_diff"] = max_diff / std::max(1e-30, max_grad);
  return j;
}

nlohmann::json InferParity(const NoctuaConfig& config, const at::Device& device,
                           const PairBatch& batch) {
  nlohmann::json j;
  std::vector<std::vector<PoseEstimate>> out;
  for (const at::Device& d : {at::Device(at::kCPU), device}) {
    StatusOr<ModelBundle> bundle = CreateModelBundle(Method::kJoint, config, d, false, 5);
    if (!bundle.ok()) return {{"error", bundle.status().ToString()}};
    PairInferenceInputs in;
    in.source_left = batch.source_left;
    in.target_left = batch.target_left;
    in.source_disparity = batch.source_disparity;
    in.target_disparity = batch.target_disparity;
    StatusOr<StereoCalibration> calib = BatchCalibration(batch.calibration);
    if (!calib.ok()) return {{"error", calib.status().ToString()}};
    in.calibration = *calib;
    StatusOr<std::vector<PoseEstimate>> r = InferPairs(*bundle, in, config, config.ransac);
    if (!r.ok()) return {{"error", r.status().ToString()}};
    out.push_back(*r);
  }
  double worst_t = 0, worst_r = 0;
  int same_outcome = 0;
  for (size_t i = 0; i < out[0].size(); ++i) {
    const SE3& a = out[0][i].T_target_source.se3();
    const SE3& b = out[1][i].T_target_source.se3();
    worst_t = std::max(worst_t, (a.translation() - b.translation()).norm());
    worst_r = std::max(worst_r, (a.rotation().transpose() * b.rotation() -
                                 Eigen::Matrix3d::Identity()).norm());
    same_outcome += out[0][i].outcome == out[1][i].outcome;
    j["pairs"].push_back({{"cpu_inliers", out[0][i].inliers},
                          {"device_inliers", out[1][i].inliers},
                          {"cpu_localized", out[0][i].localized()},
                          {"device_localized", out[1][i].localized()}});
  }
  j["max_translation_diff_m"] = worst_t;
  j["max_rotation_diff_fro"] = worst_r;
  j["same_outcome"] = same_outcome;
  j["n"] = out[0].size();
  return j;
}

nlohmann::json Speed(Method method, const NoctuaConfig& base, const at::Device& device,
                     PairLoader& loader, int64_t chunk_pixels, int steps) {
  NoctuaConfig config = base;
  config.models.matcher_chunk_pixels = chunk_pixels;
  nlohmann::json j = {{"method", std::string(MethodName(method))},
                      {"matcher_chunk_pixels", chunk_pixels}};
  StatusOr<ModelBundle> bundle = CreateModelBundle(method, config, device, true, 5);
  if (!bundle.ok()) return {{"error", bundle.status().ToString()}};
  StatusOr<std::unique_ptr<StageTrainer>> trainer = StageTrainer::Create(&*bundle, 0, config);
  if (!trainer.ok()) return {{"error", trainer.status().ToString()}};
  loader.StartEpoch(0);
  std::vector<PairBatch> batches;
  for (int i = 0; i < 3; ++i) {
    StatusOr<std::optional<PairBatch>> b = loader.Next();
    if (!b.ok() || !b->has_value()) break;
    batches.push_back(std::move(**b));
  }
  if (batches.empty()) return {{"error", "no batch"}};
  int64_t pairs = 0;
  double seconds = 0;
  try {
    for (int i = 0; i < steps + 2; ++i) {  // two warm-up steps
      const PairBatch& b = batches[i % batches.size()];
      if (i == 2) {
        Sync(device);
        ResetPeak(device);
      }
      const auto t0 = Clock::now();
      (*trainer)->ZeroGrad();
      StatusOr<StepLosses> l = (*trainer)->ForwardBackward(b, true);
      if (!l.ok()) return {{"error", l.status().ToString()}};
      (*trainer)->Step();
      Sync(device);
      if (i >= 2) {
        seconds += std::chrono::duration<double>(Clock::now() - t0).count();
        pairs += l->pairs;
      }
    }
  } catch (const std::exception& e) {
    return {{"error", std::string(e.what()).substr(0, 300)}};
  }
  j["pairs"] = pairs;
  j["seconds"] = seconds;
  j["pairs_per_s"] = pairs / seconds;
  j["ms_per_step"] = 1000.0 * seconds / steps;
  j["peak_mib"] = PeakMiB(device);
  j["peak_mib_per_pair"] = PeakMiB(device) / static_cast<double>(batches[0].samples.size());
  return j;
}

// Pairs/s of the loader by itself over at least `min_pairs` pairs (whole epochs of the train
// split, no disparity cache), after a first batch that starts the workers.
nlohmann::json LoaderSpeed(const UtiasDataset& dataset, const Manifest& manifest,
                           LoaderOptions options, const SgbmOptions& sgbm, int workers,
                           int64_t min_pairs) {
  options.workers = workers;
  options.disparity_cache.clear();
  options.prefetch_batches = std::max(options.prefetch_batches, 2 * std::max(workers, 1));
  StatusOr<std::unique_ptr<PairLoader>> loader =
      PairLoader::Create(dataset, manifest.train, options, sgbm);
  if (!loader.ok()) return {{"workers", workers}, {"error", loader.status().ToString()}};
  int64_t pairs = 0;
  double seconds = 0;
  for (int64_t epoch = 0; pairs < min_pairs; ++epoch) {
    (*loader)->StartEpoch(epoch);
    bool first = epoch == 0;
    auto t0 = Clock::now();
    for (;;) {
      StatusOr<std::optional<PairBatch>> b = (*loader)->Next();
      if (!b.ok()) return {{"workers", workers}, {"error", b.status().ToString()}};
      if (!b->has_value()) break;
      if (first) {  // the pipeline's start-up is not throughput
        first = false;
        t0 = Clock::now();
        continue;
      }
      pairs += static_cast<int64_t>((*b)->samples.size());
    }
    seconds += std::chrono::duration<double>(Clock::now() - t0).count();
  }
  return {{"workers", workers},
          {"pairs", pairs},
          {"seconds", seconds},
          {"pairs_per_s", pairs / seconds}};
}

nlohmann::json MatmulPeak(const at::Device& device) {
  if (!device.is_cuda()) return {{"skipped", "not a CUDA device"}};
  const int64_t n = 8192;
  at::Tensor a = at::randn({n, n}, at::TensorOptions().device(device).dtype(at::kBFloat16));
  at::Tensor b = at::randn({n, n}, at::TensorOptions().device(device).dtype(at::kBFloat16));
  for (int i = 0; i < 3; ++i) at::matmul(a, b);
  Sync(device);
  const int reps = 10;
  const auto t0 = Clock::now();
  for (int i = 0; i < reps; ++i) at::matmul(a, b);
  Sync(device);
  const double s = std::chrono::duration<double>(Clock::now() - t0).count() / reps;
  return {{"n", n}, {"ms", 1000 * s}, {"tflops", 2.0 * n * n * n / s / 1e12}};
}

int Run(const CommonFlags& common, const std::string& data, const std::string& manifest_path,
        const std::string& device_name, int batch_size, int steps, const std::string& json_out,
        const std::string& checkpoint_out, bool skip_parity, const std::string& speed_methods,
        bool naive_too, bool allow_tf32, const std::vector<int>& loader_workers) {
  StatusOr<NoctuaConfig> config = SetUpProcess(common, "gpu_check");
  if (!config.ok()) return ReportFatal("gpu_check", config.status());
  config->train.outlier_tolerance = std::max(config->train.outlier_tolerance, 1000.0);
  // Parity and speed are of the stage's real step (every loss), not of the TransNet warm-up.
  config->train.transnet_warmup_steps = 0;
  const at::Device device(device_name);
  StatusOr<UtiasDataset> dataset = ReadUtiasDataset(data);
  if (!dataset.ok()) return ReportFatal("gpu_check", dataset.status());
  StatusOr<Manifest> manifest = ReadManifest(manifest_path);
  if (!manifest.ok()) return ReportFatal("gpu_check", manifest.status());
  LoaderOptions lo = config->data.loader;
  lo.batch_size = batch_size;
  lo.shuffle = false;
  StatusOr<std::unique_ptr<PairLoader>> loader =
      PairLoader::Create(*dataset, manifest->train, lo, config->data.sgbm);
  if (!loader.ok()) return ReportFatal("gpu_check", loader.status());
  StatusOr<std::optional<PairBatch>> first = (*loader)->Next();
  if (!first.ok() || !first->has_value()) {
    return ReportFatal("gpu_check", first.ok() ? NotFoundError("no batch") : first.status());
  }
  const PairBatch& batch = **first;

  nlohmann::json out;
  out["device"] = device_name;
  out["image"] = {batch.source_left.size(3), batch.source_left.size(2)};
  out["batch"] = batch_size;
  if (!skip_parity) {
    // Parity in full float32: cuDNN convolutions default to TF32 on Ampere and later (10-bit
    // mantissa), which the pose gradients (through the SVD) amplify far beyond what the CPU
    // comparison can tell apart from a bug. The speed section runs with the defaults.
    const bool tf32_cudnn = at::globalContext().allowTF32CuDNN();
    const bool tf32_cublas = at::globalContext().allowTF32CuBLAS();
    at::globalContext().setAllowTF32CuDNN(allow_tf32);
    at::globalContext().setAllowTF32CuBLAS(allow_tf32);
    out["parity_tf32"] = allow_tf32;
    for (const MethodInfo& info : AllMethods()) {
      if (!info.trained()) continue;
      spdlog::info("parity: {}", info.name);
      nlohmann::json p = Parity(info.method, *config, device, batch);
      std::printf("parity %-24s loss rel %.2e  grad rel %.2e  %s\n",
                  std::string(info.name).c_str(), p.value("worst_loss_rel_diff", NAN),
                  p.value("grad_rel_diff", NAN), p.value("error", "").c_str());
      out["parity"].push_back(p);
    }
    spdlog::info("inference parity (joint)");
    out["infer"] = InferParity(*config, device, batch);
    std::printf("infer joint: %s\n", out["infer"].dump().c_str());
    at::globalContext().setAllowTF32CuDNN(tf32_cudnn);
    at::globalContext().setAllowTF32CuBLAS(tf32_cublas);
  }
  StatusOr<std::vector<Method>> timed = ParseMethodList(speed_methods);
  if (!timed.ok()) return ReportFatal("gpu_check", timed.status().WithContext("--speed-methods"));
  for (Method m : *timed) {
    if (!GetMethodInfo(m).trained()) continue;
    std::vector<int64_t> chunks = {config->models.matcher_chunk_pixels};
    if (naive_too && GetMethodInfo(m).uses_featnet()) chunks.push_back(0);
    for (int64_t chunk : chunks) {
      spdlog::info("speed: {} chunk_pixels {}", MethodName(m), chunk);
      nlohmann::json s = Speed(m, *config, device, **loader, chunk, steps);
      std::printf("speed %-24s chunk %-6lld %s\n", std::string(MethodName(m)).c_str(),
                  static_cast<long long>(chunk), s.dump().c_str());
      out["speed"].push_back(s);
    }
  }
  out["matmul_bf16"] = MatmulPeak(device);
  std::printf("matmul bf16: %s\n", out["matmul_bf16"].dump().c_str());
  for (int w : loader_workers) {
    nlohmann::json l = LoaderSpeed(*dataset, *manifest, lo, config->data.sgbm, w, 64);
    std::printf("loader %s\n", l.dump().c_str());
    out["loader"].push_back(l);
  }

  if (!checkpoint_out.empty()) {
    StatusOr<ModelBundle> bundle = CreateModelBundle(Method::kJoint, *config, at::kCPU, false, 5);
    if (!bundle.ok()) return ReportFatal("gpu_check", bundle.status());
    Checkpoint ck;
    ck.meta.method = "joint";
    ck.meta.note = "gpu_check: untrained joint model (seed 5) for serving benchmarks";
    SaveBundle(*bundle, &ck);
    if (Status s = WriteCheckpoint(checkpoint_out, ck); !s.ok()) return ReportFatal("gpu_check", s);
  }
  if (!json_out.empty()) {
    if (Status s = WriteFileAtomic(json_out, out.dump(2)); !s.ok()) {
      return ReportFatal("gpu_check", s);
    }
  }
  return 0;
}

}  // namespace
}  // namespace noctua

int main(int argc, char** argv) {
  CLI::App app{"gpu_check: CPU-vs-device agreement and device speed of the learning pipeline"};
  noctua::CommonFlags common;
  noctua::AddCommonFlags(&app, &common);
  std::string data, manifest, device = "cuda:0", json, checkpoint;
  int batch = 2, steps = 10;
  bool skip_parity = false, naive = false, allow_tf32 = false;
  std::string speed_methods = "joint";
  app.add_option("--data", data, "Dataset root (UTIAS layout)")->required();
  app.add_option("--manifest", manifest, "Manifest; its train split supplies the batches")
      ->required();
  app.add_option("--device", device, "Device to compare with the CPU")->capture_default_str();
  app.add_option("--batch", batch, "Pairs per batch")->capture_default_str();
  app.add_option("--steps", steps, "Timed training steps")->capture_default_str();
  app.add_option("--json", json, "Write the results as JSON to this file");
  app.add_option("--write-checkpoint", checkpoint, "Also write an untrained joint checkpoint");
  app.add_flag("--skip-parity", skip_parity, "Only the speed and matmul measurements");
  app.add_option("--speed-methods", speed_methods,
                 "Methods whose training step is timed (comma-separated, or 'all')")
      ->capture_default_str();
  app.add_flag("--naive-matcher", naive,
               "Also time the FeatNet methods with the naive (unchunked) dense matcher");
  app.add_flag("--parity-tf32", allow_tf32, "Leave TF32 on for the parity section");
  std::vector<int> loader_workers;
  app.add_option("--loader-workers", loader_workers,
                 "Also time the data loader alone with each of these worker counts")
      ->delimiter(',')
      ->check(CLI::NonNegativeNumber);
  NOCTUA_CLI_PARSE(app, argc, argv);
  return noctua::Run(common, data, manifest, device, batch, steps, json, checkpoint, skip_parity,
                     speed_methods, naive, allow_tf32, loader_workers);
}
