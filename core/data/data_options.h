// The "data" config section: how pairs are drawn from a dataset (the paper's protocol), the
// StereoSGBM parameters (the public code's: docs/data.md, Disparity) and the loader's threading.
// Header-only so that core/config can hold the section without linking the data library.
#ifndef NOCTUA_CORE_DATA_DATA_OPTIONS_H_
#define NOCTUA_CORE_DATA_DATA_OPTIONS_H_

#include <fmt/format.h>

#include <cstdint>
#include <string>
#include <vector>

#include "core/util/fields.h"
#include "core/util/status.h"

namespace noctua {

// Pairs (map vertex on the reference run, live vertex on a query run) and their split.
// Paper: one daytime reference run, nine night query runs, 20,000 training pairs and 4,000
// non-overlapping test pairs. Splits are by run: no query run gives pairs to both splits.
struct PairOptions {
  int reference_run = 0;        // the daytime map run (run 0 is the teach run)
  std::vector<int> query_runs;  // empty: the runs whose images were taken at night (below)
  std::vector<int> test_runs;   // empty: every third query run, spread over the night
  int train_pairs = 20000;
  int test_pairs = 4000;
  // The public code pairs vertices within this many pose-graph edges.
  int max_topological_distance = 4;
  int64_t seed = 0;
  // Night, for choosing query runs from timestamps_images.txt: the run's median image time,
  // shifted to local time by utc_offset_hours, falls in [night_start_hour, night_end_hour)
  // (wrapping over midnight). In-the-Dark was recorded in Toronto in summer (UTC-4).
  double utc_offset_hours = -4.0;
  double night_start_hour = 21.0;
  double night_end_hour = 6.0;

  Status Validate() const {
    if (reference_run < 0) return InvalidArgumentError("data.pairs.reference_run: must be >= 0");
    if (train_pairs < 0 || test_pairs < 0) {
      return InvalidArgumentError("data.pairs.train_pairs / test_pairs: must be >= 0");
    }
    if (max_topological_distance < 1) {
      return InvalidArgumentError("data.pairs.max_topological_distance: must be >= 1");
    }
    for (double h : {night_start_hour, night_end_hour}) {
      if (!(h >= 0 && h <= 24)) {
        return InvalidArgumentError(
            fmt::format("data.pairs.night_*_hour: must be in [0, 24] (got {})", h));
      }
    }
    for (int r : query_runs) {
      if (r == reference_run) {
        return InvalidArgumentError(
            fmt::format("data.pairs.query_runs: contains the reference run {}", r));
      }
    }
    return Status::Ok();
  }
  void VisitFields(FieldVisitor& v) {
    v.Field("reference_run", reference_run, "daytime map run the source images come from");
    v.Field("query_runs", query_runs, "night runs the target images come from (empty: by time)");
    v.Field("test_runs", test_runs, "query runs held out for testing (empty: every third)");
    v.Field("train_pairs", train_pairs, "training pairs (paper: 20,000)");
    v.Field("test_pairs", test_pairs, "test pairs (paper: 4,000)");
    v.Field("max_topological_distance", max_topological_distance,
            "map and live vertex at most this many pose-graph edges apart (public code: 4)");
    v.Field("seed", seed, "sampling seed; the same seed gives the same pairs");
    v.Field("utc_offset_hours", utc_offset_hours, "local time = UTC + this, for night detection");
    v.Field("night_start_hour", night_start_hour, "local hour at which night begins");
    v.Field("night_end_hour", night_end_hour, "local hour at which night ends");
  }
};

// OpenCV StereoSGBM on grey images; the public code's values (docs/data.md, Disparity).
struct SgbmOptions {
  int min_disparity = 0;
  int num_disparities = 48;
  int block_size = 5;
  int pre_filter_cap = 30;
  int uniqueness_ratio = 20;
  int p1 = 200;
  int p2 = 800;
  int speckle_window_size = 200;
  int speckle_range = 1;
  int disp12_max_diff = -1;
  double min_value = 1e-4;  // disparities below are clamped up to this

  Status Validate() const {
    if (num_disparities <= 0 || num_disparities % 16 != 0) {
      return InvalidArgumentError(
          fmt::format("data.sgbm.num_disparities: must be a positive multiple of 16 (got {})",
                      num_disparities));
    }
    if (block_size < 1 || block_size % 2 == 0) {
      return InvalidArgumentError(
          fmt::format("data.sgbm.block_size: must be odd and >= 1 (got {})", block_size));
    }
    if (p1 < 0 || p2 <= p1) {
      return InvalidArgumentError("data.sgbm.p1/p2: need 0 <= p1 < p2");
    }
    if (!(min_value > 0)) return InvalidArgumentError("data.sgbm.min_value: must be > 0");
    return Status::Ok();
  }
  // A canonical text of every parameter: part of the disparity cache key.
  std::string Key() const {
    return fmt::format("sgbm-v1:{}:{}:{}:{}:{}:{}:{}:{}:{}:{}:{:.17g}", min_disparity,
                       num_disparities, block_size, pre_filter_cap, uniqueness_ratio, p1, p2,
                       speckle_window_size, speckle_range, disp12_max_diff, min_value);
  }
  void VisitFields(FieldVisitor& v) {
    v.Field("min_disparity", min_disparity, "StereoSGBM minDisparity");
    v.Field("num_disparities", num_disparities, "StereoSGBM numDisparities (multiple of 16)");
    v.Field("block_size", block_size, "StereoSGBM blockSize (odd)");
    v.Field("pre_filter_cap", pre_filter_cap, "StereoSGBM preFilterCap");
    v.Field("uniqueness_ratio", uniqueness_ratio, "StereoSGBM uniquenessRatio");
    v.Field("p1", p1, "StereoSGBM P1");
    v.Field("p2", p2, "StereoSGBM P2");
    v.Field("speckle_window_size", speckle_window_size, "StereoSGBM speckleWindowSize");
    v.Field("speckle_range", speckle_range, "StereoSGBM speckleRange");
    v.Field("disp12_max_diff", disp12_max_diff, "StereoSGBM disp12MaxDiff (-1: off)");
    v.Field("min_value", min_value, "disparities (pixels) below this are clamped to it");
  }
};

// Batching and threads of the training loader (core/data/loader.h).
struct LoaderOptions {
  int batch_size = 2;        // pairs per batch
  int workers = 2;           // decoding / disparity threads; 0: on the consumer's thread
  int prefetch_batches = 4;  // batches ready or in flight ahead of the consumer
  bool shuffle = true;       // reshuffle the sample order every epoch (seeded)
  bool drop_last = false;    // drop a final partial batch
  bool load_right = false;   // also yield the right images
  int64_t seed = 0;
  std::string disparity_cache;  // directory of the SGBM cache; empty: no cache
  // Whether a trainer reads the next micro-batch on a background thread while the current one
  // trains (core/train/batch_prefetcher.h): "on", "off", or "auto": on when training on a
  // GPU, off on the CPU, where the read competes with the step for the same cores
  // (docs/training.md, "Read-ahead").
  std::string read_ahead = "auto";

  Status Validate() const {
    if (batch_size < 1) return InvalidArgumentError("data.loader.batch_size: must be >= 1");
    if (read_ahead != "auto" && read_ahead != "on" && read_ahead != "off") {
      return InvalidArgumentError("data.loader.read_ahead: '" + read_ahead +
                                  "' is not auto, on or off");
    }
    if (workers < 0) return InvalidArgumentError("data.loader.workers: must be >= 0");
    if (prefetch_batches < 1) {
      return InvalidArgumentError("data.loader.prefetch_batches: must be >= 1");
    }
    return Status::Ok();
  }
  void VisitFields(FieldVisitor& v) {
    v.Field("batch_size", batch_size, "pairs per batch");
    v.Field("workers", workers, "worker threads (decode + disparity); 0: on the caller's thread");
    v.Field("prefetch_batches", prefetch_batches, "batches prepared ahead of the consumer");
    v.Field("shuffle", shuffle, "reshuffle every epoch");
    v.Field("drop_last", drop_last, "drop the last partial batch");
    v.Field("load_right", load_right, "also load the right images");
    v.Field("seed", seed, "shuffle seed");
    v.Field("disparity_cache", disparity_cache, "SGBM cache directory (empty: none)");
    v.Field("read_ahead", read_ahead,
            "train: read the next micro-batch during the current one (auto: on a GPU only, on, "
            "off)");
  }
};

struct DataOptions {
  std::string root;  // dataset root (UTIAS layout); empty: given on the command line
  PairOptions pairs;
  SgbmOptions sgbm;
  LoaderOptions loader;

  Status Validate() const {
    NOCTUA_RETURN_IF_ERROR(pairs.Validate());
    NOCTUA_RETURN_IF_ERROR(sgbm.Validate());
    return loader.Validate();
  }
  void VisitFields(FieldVisitor& v) {
    v.Field("root", root, "dataset root in the UTIAS layout");
    v.Nested("pairs", pairs, "pair sampling and train/test split (the paper's protocol)");
    v.Nested("sgbm", sgbm, "StereoSGBM disparity (public parameters)");
    v.Nested("loader", loader, "training loader threads and batching");
  }
};

}  // namespace noctua

#endif  // NOCTUA_CORE_DATA_DATA_OPTIONS_H_
