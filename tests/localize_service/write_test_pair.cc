// Writes one rendered test pair (tests/localize_service/test_pairs.h) as PNG files for the
// tests that drive the binaries (the CLI, the Python client):
//   write_test_pair DIR  ->  DIR/{source,target}_{left,right}.png, DIR/calibration.json,
//                            DIR/truth.json ({"T_target_source": [16 numbers, row-major]})
#include <cstdio>
#include <string>

#include <fmt/format.h>

#include "core/data/image_codec.h"
#include "core/util/files.h"
#include "tests/localize_service/test_pairs.h"

int main(int argc, char** argv) {
  using namespace noctua;
  if (argc != 2) {
    std::fprintf(stderr, "usage: %s DIR\n", argv[0]);
    return 2;
  }
  const std::string dir = argv[1];
  if (!MakeDirectories(dir).ok()) return 1;
  const testing::TestPair pair = testing::MakeTestPair();
  const std::pair<const char*, const Image*> files[] = {
      {"source_left.png", &pair.source.left},
      {"source_right.png", &pair.source.right},
      {"target_left.png", &pair.target.left},
      {"target_right.png", &pair.target.right}};
  for (const auto& [name, image] : files) {
    if (Status s = WriteImageFile(dir + "/" + name, *image); !s.ok()) {
      std::fprintf(stderr, "%s\n", s.ToString().c_str());
      return 1;
    }
  }
  const StereoCalibration& c = pair.source.calibration;
  std::string calib = fmt::format(
      "{{\"width\": 128, \"height\": 96, \"fu\": {}, \"fv\": {}, \"cu\": {}, \"cv\": {}, "
      "\"baseline\": {}}}\n",
      c.fu, c.fv, c.cu, c.cv, c.baseline);
  std::string truth = "{\"T_target_source\": [";
  const auto m = pair.T_target_source.RowMajor();
  for (size_t i = 0; i < m.size(); ++i) truth += fmt::format("{}{:.17g}", i ? ", " : "", m[i]);
  truth += "]}\n";
  if (!WriteFileAtomic(dir + "/calibration.json", calib).ok() ||
      !WriteFileAtomic(dir + "/truth.json", truth).ok()) {
    return 1;
  }
  std::printf("%s\n", dir.c_str());
  return 0;
}
