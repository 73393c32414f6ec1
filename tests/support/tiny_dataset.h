// A tiny rendered day/night dataset for tests: a few runs of a short route at 64 x 48,
// rendered once per test process into a temporary directory, with a manifest of train and
// test pairs made by the data pipeline.
#ifndef NOCTUA_TESTS_SUPPORT_TINY_DATASET_H_
#define NOCTUA_TESTS_SUPPORT_TINY_DATASET_H_

#include <string>

#include "core/config/config.h"
#include "core/util/status.h"

namespace noctua::testing {

struct TinyDataset {
  std::string root;      // UTIAS layout
  std::string manifest;  // manifest file
  NoctuaConfig config;   // the config it was made with (image size, pairs, camera)
};

struct TinyDatasetOptions {
  int width = 64;
  int height = 48;
  int runs = 4;
  int frames = 24;
  int train_pairs = 24;
  int test_pairs = 8;
  int64_t seed = 7;
  double first_repeat_hour = 22.0;  // the repeats (the teach run is at noon), hourly
  int num_disparities = 16;         // SGBM's range: 16 leaves 48 of 64 columns at 64 x 48
};

// Renders (once per process and option set) and returns the dataset. Aborts the test on error.
const TinyDataset& GetTinyDataset(const TinyDatasetOptions& options = {});

}  // namespace noctua::testing

#endif  // NOCTUA_TESTS_SUPPORT_TINY_DATASET_H_
