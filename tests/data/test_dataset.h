// Small synthetic datasets in the UTIAS layout for the data tests: a straight route, a teach
// run and repeat runs with known vehicle poses, and stereo images of a textured wall facing the
// camera, so that the true disparity is known in closed form. Test-only.
#ifndef NOCTUA_TESTS_DATA_TEST_DATASET_H_
#define NOCTUA_TESTS_DATA_TEST_DATASET_H_

#include <map>
#include <string>
#include <vector>

#include "core/data/utias_layout.h"
#include "core/geometry/se3.h"

namespace noctua {
namespace testing_data {

struct TestDatasetOptions {
  int runs = 3;     // the teach run 0 and runs - 1 repeats
  int frames = 12;  // vertices per run
  int width = 64;   // multiple of 16
  int height = 48;
  double spacing = 1.0;    // metres between teach vertices
  int wall_disparity = 8;  // integer disparity of the wall in pixels (the right image is shifted)
  bool depth = true;       // write depth/left
  uint64_t seed = 1;
};

struct TestDataset {
  std::string root;
  DatasetCalibration calibration;
  // World pose of every vertex, T_world_vehicle (p_world = T p_vehicle).
  std::map<VertexId, SE3> T_world_vehicle;
  std::map<int, std::vector<PoseGraphEdge>> edges;  // per run, as written
  double wall_depth = 0;                            // z of the wall, metres
};

// A fresh temporary directory (removed by the caller when it wants).
std::string MakeTempDir(const std::string& tag);

// Writes the dataset under `root`.
TestDataset WriteTestDataset(const std::string& root, const TestDatasetOptions& options);

}  // namespace testing_data
}  // namespace noctua

#endif  // NOCTUA_TESTS_DATA_TEST_DATASET_H_
