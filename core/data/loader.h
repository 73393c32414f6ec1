// The training loader: worker threads decode a manifest's pairs, compute (or fetch cached)
// SGBM disparities and stack them into batched tensors, a bounded number of batches ahead of
// the consumer. Batches come out in a fixed order for a given (seed, epoch), whatever the
// number of workers.
//
//   NOCTUA_ASSIGN_OR_RETURN(auto loader, PairLoader::Create(dataset, manifest.train, options,
//   sgbm)); for (int64_t epoch = 0; epoch < epochs; ++epoch) {
//     loader->StartEpoch(epoch);
//     while (true) {
//       NOCTUA_ASSIGN_OR_RETURN(std::optional<PairBatch> batch, loader->Next());
//       if (!batch) break;
//       ... batch->source_left ...
//     }
//   }
//
// Thread-safety: one consumer thread calls StartEpoch and Next; the workers are internal.
// Destroying the loader stops and joins them.
#ifndef NOCTUA_CORE_DATA_LOADER_H_
#define NOCTUA_CORE_DATA_LOADER_H_

#include <ATen/core/Tensor.h>

#include <cstdint>
#include <memory>
#include <optional>
#include <vector>

#include "core/data/data_options.h"
#include "core/data/samples.h"
#include "core/data/utias_layout.h"
#include "core/util/status.h"

namespace noctua {

// One batch of N pairs, every tensor on the CPU. Images are RGB float32 in [0, 1]; the
// disparities those of ComputeDisparity (pixels, clamped below at SgbmOptions::min_value).
struct PairBatch {
  at::Tensor source_left;       // N x 3 x H x W float32 (day, map)
  at::Tensor target_left;       // N x 3 x H x W float32 (night, live)
  at::Tensor source_right;      // N x 3 x H x W, only with LoaderOptions::load_right
  at::Tensor target_right;      //   (undefined tensors otherwise)
  at::Tensor source_disparity;  // N x H x W float32
  at::Tensor target_disparity;  // N x H x W float32
  at::Tensor calibration;       // N x 5 float64: fu, fv, cu, cv, baseline
  at::Tensor T_ts;              // N x 4 x 4 float64: p_t = T_ts p_s (left-camera frames)
  at::Tensor sample_ids;        // N int64 (Sample::id)
  std::vector<Sample> samples;  // the N samples, in batch order
};

class PairLoader {
 public:
  // `samples` are a manifest split (their vertices must exist in `dataset`). Starts the
  // workers on epoch 0. INVALID_ARGUMENT for bad options or an empty sample list.
  static StatusOr<std::unique_ptr<PairLoader>> Create(const UtiasDataset& dataset,
                                                      std::vector<Sample> samples,
                                                      const LoaderOptions& options,
                                                      const SgbmOptions& sgbm);
  ~PairLoader();
  PairLoader(const PairLoader&) = delete;
  PairLoader& operator=(const PairLoader&) = delete;

  // Restarts at the first batch of `epoch` (order: the samples shuffled with (seed, epoch) when
  // shuffle is on, else as given). Batches prepared for the previous epoch are dropped.
  void StartEpoch(int64_t epoch);

  // The next batch of the current epoch, std::nullopt after its last one. A failure while
  // preparing a batch (a missing or corrupt image, ...) comes back here, naming the sample;
  // the epoch can be restarted afterwards.
  StatusOr<std::optional<PairBatch>> Next();

  // The batch of the given samples (indices into the `samples` given to Create, in this
  // order), built on the calling thread; for random access (data-parallel workers read the
  // pairs their shard names). OUT_OF_RANGE for an index past the end. Safe to call from any
  // thread, alongside Next. With LoaderOptions::workers = 0 no background thread runs and
  // Next builds each batch on the caller's thread too.
  StatusOr<PairBatch> Read(const std::vector<size_t>& indices);

  int64_t batches_per_epoch() const;
  size_t num_samples() const;
  // Disparity cache hits and misses so far (both zero without a cache directory).
  int64_t cache_hits() const;
  int64_t cache_misses() const;

  class Impl;

 private:
  explicit PairLoader(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// The order of `n` samples in `epoch` (a permutation of 0 .. n-1): seeded Fisher-Yates when
// shuffle, else the identity. Exposed for tests.
std::vector<size_t> EpochOrder(size_t n, bool shuffle, int64_t seed, int64_t epoch);

}  // namespace noctua

#endif  // NOCTUA_CORE_DATA_LOADER_H_
