// Manifests: a drawn split written down, so that training, the coordinator and evaluation all
// see the same pairs. A manifest is a text file:
//
//   noctua-manifest 1
//   dataset /data/in-the-dark
//   dataset_sha256 <hex: the dataset's pose graph and calibration, see DatasetFingerprint>
//   reference_run 0
//   train_runs 1,5,6
//   test_runs 2,11
//   seed 0
//   max_topological_distance 4
//   # split,id,source_run,source_pose,target_run,target_pose,T_ts (16 numbers, row-major)
//   train,0,0,15,5,17,0.99999,...
//   ...
//   test,20000,0,311,11,309,...
//   sha256 <hex of every byte before this line>
//
// T_ts (p_t = T_ts p_s, left-camera frames) is written at round-trip precision, so a read
// manifest reproduces the labels bit for bit. The closing checksum catches truncation and edits.
// Thread-safety: pure functions.
#ifndef NOCTUA_CORE_DATA_MANIFEST_H_
#define NOCTUA_CORE_DATA_MANIFEST_H_

#include <string>
#include <vector>

#include "core/data/samples.h"
#include "core/data/utias_layout.h"
#include "core/util/status.h"

namespace noctua {

struct Manifest {
  std::string dataset_root;
  std::string dataset_sha256;
  SplitPlan plan;
  int64_t seed = 0;
  int max_topological_distance = 4;
  std::vector<Sample> train;
  std::vector<Sample> test;

  const std::vector<Sample>& samples(Split split) const {
    return split == Split::kTrain ? train : test;
  }
};

// SHA-256 over the dataset's canonical pose graph text (every run's rows formatted as the
// writer formats them, in run order) and its calibration: the same graph gives the same
// fingerprint however its files were formatted.
std::string DatasetFingerprint(const UtiasDataset& dataset);

// A manifest of sampled pairs from `dataset`.
Manifest MakeManifest(const UtiasDataset& dataset, const PairOptions& options,
                      const SampledPairs& pairs);

std::string FormatManifest(const Manifest& manifest);
// Errors name `path` and the line: a missing or wrong checksum is DATA_LOSS, a malformed line
// INVALID_ARGUMENT.
StatusOr<Manifest> ParseManifest(const std::string& text, const std::string& path);

Status WriteManifest(const std::string& path, const Manifest& manifest);  // atomic
StatusOr<Manifest> ReadManifest(const std::string& path);

// FAILED_PRECONDITION when `dataset` is not the one the manifest was drawn from (by
// fingerprint), naming both hashes.
Status CheckManifestMatches(const Manifest& manifest, const UtiasDataset& dataset);

}  // namespace noctua

#endif  // NOCTUA_CORE_DATA_MANIFEST_H_
