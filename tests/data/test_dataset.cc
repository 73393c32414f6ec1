#include "tests/data/test_dataset.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <random>

#include "core/data/image.h"
#include "core/util/files.h"

namespace noctua {
namespace testing_data {

namespace {
// Removes the directories made by MakeTempDir when the test binary exits (set
// NOCTUA_KEEP_TEST_DIRS=1 to keep them for inspection).
struct TempDirs {
  std::vector<std::string> dirs;
  ~TempDirs() {
    if (std::getenv("NOCTUA_KEEP_TEST_DIRS") != nullptr) return;
    std::error_code ec;
    for (const std::string& d : dirs) std::filesystem::remove_all(d, ec);
  }
};
TempDirs& Dirs() {
  static TempDirs dirs;
  return dirs;
}
}  // namespace

std::string MakeTempDir(const std::string& tag) {
  const char* base = std::getenv("TEST_TMPDIR");
  std::string pattern = std::string(base ? base : "/tmp") + "/noctua_" + tag + "_XXXXXX";
  std::vector<char> buf(pattern.begin(), pattern.end());
  buf.push_back('\0');
  const char* dir = ::mkdtemp(buf.data());
  EXPECT_NE(dir, nullptr);
  if (dir != nullptr) Dirs().dirs.push_back(dir);
  return dir ? std::string(dir) : pattern;
}

TestDataset WriteTestDataset(const std::string& root, const TestDatasetOptions& o) {
  TestDataset ds;
  ds.root = root;
  ds.calibration.width = o.width;
  ds.calibration.height = o.height;
  ds.calibration.stereo = StereoCalibration{}.Scaled(o.width / 512.0, o.height / 384.0);
  ds.wall_depth = ds.calibration.stereo.fu * ds.calibration.stereo.baseline / o.wall_disparity;
  StatusOr<UtiasWriter> writer = UtiasWriter::Create(root, ds.calibration);
  EXPECT_TRUE(writer.ok()) << writer.status();
  std::mt19937_64 rng(o.seed);
  std::uniform_real_distribution<double> uni(-1.0, 1.0);
  std::uniform_int_distribution<int> byte(0, 255);

  for (int run = 0; run < o.runs; ++run) {
    const double lateral = run == 0 ? 0.0 : 0.3 * uni(rng);
    const double along = run == 0 ? 0.0 : 0.2 * uni(rng);
    for (int i = 0; i < o.frames; ++i) {
      const double yaw = (run == 0 ? 0.01 : 0.04) * uni(rng);
      const double roll = 0.005 * uni(rng), pitch = 0.005 * uni(rng);
      ds.T_world_vehicle[VertexId{run, i}] =
          SE3(RotationFromRollPitchYaw(roll, pitch, yaw),
              Eigen::Vector3d(i * o.spacing + along + 0.05 * uni(rng), lateral + 0.02 * uni(rng),
                              0.01 * uni(rng)));
    }
  }
  for (int run = 0; run < o.runs; ++run) {
    std::vector<PoseGraphEdge>& edges = ds.edges[run];
    std::map<int, int64_t> stamps;
    for (int i = 0; i < o.frames; ++i) {
      const VertexId own{run, i};
      if (run == kTeachRun && i + 1 == o.frames) {
        // The teach run's last vertex has no forward edge.
      } else {
        const VertexId other = run == kTeachRun ? VertexId{0, i + 1} : VertexId{0, i};
        edges.push_back(MakeEdge(
            own, other, ds.T_world_vehicle.at(other).Inverse() * ds.T_world_vehicle.at(own)));
      }
      stamps[i] = 1468000000LL * 1000000000LL + run * 3600LL * 1000000000LL + i * 1000000000LL;

      // A random-texture wall at integer disparity: right(x) = left(x + d).
      Image left(o.width, o.height, 3), right(o.width, o.height, 3);
      for (int y = 0; y < o.height; ++y) {
        for (int x = 0; x < o.width; ++x) {
          const int v = byte(rng);
          for (int c = 0; c < 3; ++c) left.at(x, y, c) = static_cast<uint8_t>((v + 40 * c) & 255);
        }
      }
      for (int y = 0; y < o.height; ++y) {
        for (int x = 0; x < o.width; ++x) {
          for (int c = 0; c < 3; ++c) {
            right.at(x, y, c) = x + o.wall_disparity < o.width ? left.at(x + o.wall_disparity, y, c)
                                                               : static_cast<uint8_t>(byte(rng));
          }
        }
      }
      EXPECT_TRUE(writer->WriteStereoPair(own, left, right).ok());
      if (o.depth) {
        FloatImage depth(o.width, o.height, static_cast<float>(ds.wall_depth));
        EXPECT_TRUE(writer->WriteDepth(own, StereoSide::kLeft, depth).ok());
      }
    }
    Status s = writer->WriteRunFiles(run, edges, stamps);
    EXPECT_TRUE(s.ok()) << s;
  }
  return ds;
}

}  // namespace testing_data
}  // namespace noctua
