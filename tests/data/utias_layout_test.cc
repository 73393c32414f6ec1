#include "core/data/utias_layout.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <random>

#include "core/data/image_codec.h"
#include "core/util/files.h"
#include "tests/data/test_dataset.h"

namespace noctua {
namespace {

using testing_data::MakeTempDir;
using testing_data::TestDatasetOptions;
using testing_data::WriteTestDataset;

bool BitEqual(const std::array<double, 16>& a, const std::array<double, 16>& b) {
  return std::memcmp(a.data(), b.data(), sizeof(double) * 16) == 0;
}

TEST(FormatRoundTripTest, EveryDoubleParsesBackExactly) {
  std::mt19937_64 rng(11);
  for (int i = 0; i < 20000; ++i) {
    uint64_t bits = rng();
    double x;
    std::memcpy(&x, &bits, 8);
    if (!std::isfinite(x)) continue;
    const std::string s = FormatRoundTrip(x);
    const double y = std::strtod(s.c_str(), nullptr);
    ASSERT_EQ(std::memcmp(&x, &y, 8), 0) << s;
  }
  EXPECT_EQ(FormatRoundTrip(0.1), "0.1");  // shortest, not 0.10000000000000001
  EXPECT_EQ(FormatRoundTrip(-1), "-1");
  EXPECT_EQ(FormatRoundTrip(-0.0), "-0");
}

TEST(UtiasLayoutTest, PathsFollowTheLayout) {
  UtiasLayout l("/data/itd/");
  EXPECT_EQ(l.ImagePath({3, 120}, StereoSide::kLeft),
            "/data/itd/run_000003/images/left/000120.png");
  EXPECT_EQ(l.ImagePath({0, 7}, StereoSide::kRight),
            "/data/itd/run_000000/images/right/000007.png");
  EXPECT_EQ(l.TransformsPath(0), "/data/itd/run_000000/transforms_temporal.txt");
  EXPECT_EQ(l.TransformsPath(12), "/data/itd/run_000012/transforms_spatial.txt");
  EXPECT_EQ(l.DepthPath({2, 5}, StereoSide::kLeft), "/data/itd/run_000002/depth/left/000005.pfm");
  EXPECT_EQ(l.CalibrationPath(), "/data/itd/calibration.json");
}

TEST(UtiasLayoutTest, WrittenAndReadBackGivesIdenticalTransformsToTheLastDigit) {
  const std::string root = MakeTempDir("layout");
  TestDatasetOptions o;
  o.runs = 3;
  o.frames = 6;
  const auto ds = WriteTestDataset(root, o);
  StatusOr<UtiasDataset> read = ReadUtiasDataset(root);
  ASSERT_TRUE(read.ok()) << read.status();
  ASSERT_EQ(read->runs.size(), 3u);
  EXPECT_TRUE(read->calibration_from_file);
  EXPECT_EQ(read->calibration.width, o.width);
  EXPECT_EQ(read->calibration.stereo.fu, ds.calibration.stereo.fu);  // exact
  EXPECT_EQ(read->calibration.stereo.cv, ds.calibration.stereo.cv);
  EXPECT_EQ(read->calibration.T_sv, ds.calibration.T_sv);
  for (const RunData& run : read->runs) {
    const auto& written = ds.edges.at(run.run);
    ASSERT_EQ(run.edges.size(), written.size());
    for (size_t i = 0; i < written.size(); ++i) {
      EXPECT_EQ(run.edges[i].own, written[i].own);
      EXPECT_EQ(run.edges[i].other, written[i].other);
      EXPECT_TRUE(BitEqual(run.edges[i].T_row_major, written[i].T_row_major)) << i;
      EXPECT_EQ(run.edges[i].line, static_cast<int>(i) + 1);
    }
    EXPECT_EQ(run.poses.size(), static_cast<size_t>(o.frames));
    EXPECT_EQ(run.timestamps_ns.size(), static_cast<size_t>(o.frames));
    EXPECT_EQ(run.timestamps_ns.at(2),
              1468000000LL * 1000000000LL + run.run * 3600000000000LL + 2000000000LL);
    EXPECT_TRUE(run.has_depth);
  }
}

TEST(UtiasLayoutTest, EdgeDirectionIsOtherFromOwn) {
  // The temporal row of a vehicle that drove 1 m straight ahead: vertex 7's origin is 1 m
  // behind vertex 8, so T_8_7 has translation (-1, 0, 0).
  const std::string text = "0,7,0,8,1,0,0,-1,0,1,0,0,0,0,1,0,0,0,0,1\n";
  StatusOr<std::vector<PoseGraphEdge>> e = ParseTransformsFile(text, "t.txt", 0);
  ASSERT_TRUE(e.ok()) << e.status();
  const SE3 T = (*e)[0].T_other_own();
  const Eigen::Vector3d origin7_in_8 = T * Eigen::Vector3d::Zero();
  EXPECT_DOUBLE_EQ(origin7_in_8.x(), -1.0);
  // And the test world agrees: edges are T_world_other^-1 T_world_own.
  const std::string root = MakeTempDir("direction");
  TestDatasetOptions o;
  o.runs = 2;
  o.frames = 3;
  const auto ds = WriteTestDataset(root, o);
  const PoseGraphEdge& spatial = ds.edges.at(1)[1];
  const Eigen::Vector3d p_world(4, -2, 1);
  const Eigen::Vector3d p_own = ds.T_world_vehicle.at(spatial.own).Inverse() * p_world;
  const Eigen::Vector3d p_other = ds.T_world_vehicle.at(spatial.other).Inverse() * p_world;
  EXPECT_LT((spatial.T_other_own() * p_own - p_other).norm(), 1e-12);
}

TEST(UtiasLayoutTest, IdsWrittenAsFloatsAndCommentsAreAccepted) {
  const std::string text =
      "# run,pose,...\n"
      "0.000000e+00,1.000000e+00,0,2,1,0,0,0,0,1,0,0,0,0,1,0,0,0,0,1\r\n\n";
  StatusOr<std::vector<PoseGraphEdge>> e = ParseTransformsFile(text, "t.txt", 0);
  ASSERT_TRUE(e.ok()) << e.status();
  ASSERT_EQ(e->size(), 1u);
  EXPECT_EQ((*e)[0].own, (VertexId{0, 1}));
  EXPECT_EQ((*e)[0].line, 2);
}

// Each malformed row gives INVALID_ARGUMENT naming the file and the line.
TEST(UtiasLayoutTest, MalformedRowsNameFileAndLine) {
  const std::string good = "2,0,0,0,1,0,0,0,0,1,0,0,0,0,1,0,0,0,0,1\n";
  struct Case {
    std::string row;
    std::string expect;
  } cases[] = {
      {"2,1,0,1,1,0,0,0,0,1,0,0,0,0,1,0,0,0,0\n", "expected 20 comma-separated numbers"},
      {"2,1,0,1,1,0,0,0,0,1,0,0,0,0,1,0,0,0,0,1,5\n", "got 21"},
      {"2,1,0,1,1,0,0,x,0,1,0,0,0,0,1,0,0,0,0,1\n", "T03 (column 8): \"x\" is not a number"},
      {"2,1,0,1,1,0,0,nan,0,1,0,0,0,0,1,0,0,0,0,1\n", "T03 is not finite"},
      {"2,1,0,1,1,0,0,inf,0,1,0,0,0,0,1,0,0,0,0,1\n", "T03 is not finite"},
      {"2,1,0,1,2,0,0,0,0,1,0,0,0,0,1,0,0,0,0,1\n", "not rigid"},
      {"2,1,0,1,1,0,0,0,0,1,0,0,0,0,1,0,0,0,1,1\n", "not rigid"},
      {"2,1.5,0,1,1,0,0,0,0,1,0,0,0,0,1,0,0,0,0,1\n", "pose: \"1.5\" is not a non-negative"},
      {"3,1,0,1,1,0,0,0,0,1,0,0,0,0,1,0,0,0,0,1\n", "differs from the folder's run 2"},
      {"2,1,4,1,1,0,0,0,0,1,0,0,0,0,1,0,0,0,0,1\n", "spatial edges link to the teach run"},
  };
  for (const Case& c : cases) {
    StatusOr<std::vector<PoseGraphEdge>> e =
        ParseTransformsFile(good + "\n" + c.row, "/d/run_000002/transforms_spatial.txt", 2);
    ASSERT_FALSE(e.ok()) << c.row;
    EXPECT_EQ(e.status().code(), StatusCode::kInvalidArgument);
    EXPECT_EQ(e.status().message().rfind("/d/run_000002/transforms_spatial.txt:3: ", 0), 0u)
        << e.status();
    EXPECT_NE(e.status().message().find(c.expect), std::string::npos) << e.status();
  }
}

TEST(UtiasLayoutTest, MalformedRowInADatasetNamesFileAndLine) {
  const std::string root = MakeTempDir("malformed");
  TestDatasetOptions o;
  o.runs = 2;
  o.frames = 4;
  WriteTestDataset(root, o);
  const std::string path = UtiasLayout(root).TransformsPath(1);
  std::string text = *ReadFileToString(path);
  // Drop the last number of the third row.
  std::vector<std::string> lines;
  size_t start = 0;
  for (size_t end; (end = text.find('\n', start)) != std::string::npos; start = end + 1) {
    lines.push_back(text.substr(start, end - start));
  }
  lines[2] = lines[2].substr(0, lines[2].rfind(','));
  std::string edited;
  for (const auto& l : lines) edited += l + "\n";
  ASSERT_TRUE(WriteFileAtomic(path, edited).ok());
  StatusOr<UtiasDataset> ds = ReadUtiasDataset(root);
  ASSERT_FALSE(ds.ok());
  EXPECT_EQ(ds.status().message().rfind(path + ":3: expected 20", 0), 0u) << ds.status();
  EXPECT_NE(ds.status().message().find("got 19"), std::string::npos) << ds.status();
}

TEST(UtiasLayoutTest, MissingImageNamesTheImageAndTheRow) {
  const std::string root = MakeTempDir("missing");
  TestDatasetOptions o;
  o.runs = 2;
  o.frames = 4;
  WriteTestDataset(root, o);
  const UtiasLayout layout(root);
  const std::string image = layout.ImagePath({1, 2}, StereoSide::kRight);
  std::filesystem::remove(image);
  StatusOr<UtiasDataset> ds = ReadUtiasDataset(root);
  ASSERT_FALSE(ds.ok());
  EXPECT_EQ(ds.status().code(), StatusCode::kNotFound);
  EXPECT_EQ(ds.status().message(),
            layout.TransformsPath(1) + ":3: vertex (1, 2): missing image " + image);
  // Without the image check the dataset reads.
  UtiasReadOptions no_check;
  no_check.check_images = false;
  EXPECT_TRUE(ReadUtiasDataset(root, no_check).ok());
}

TEST(UtiasLayoutTest, CorruptPngNamesTheRowAndTheImage) {
  const std::string root = MakeTempDir("corrupt");
  TestDatasetOptions o;
  o.runs = 2;
  o.frames = 4;
  o.depth = false;
  WriteTestDataset(root, o);
  const UtiasLayout layout(root);
  const std::string image = layout.ImagePath({1, 3}, StereoSide::kLeft);
  std::string png = *ReadFileToString(image);
  png[png.size() / 2] ^= 0x40;
  ASSERT_TRUE(WriteFileAtomic(image, png).ok());
  UtiasReadOptions decode;
  decode.decode_images = true;
  StatusOr<UtiasDataset> ds = ReadUtiasDataset(root, decode);
  ASSERT_FALSE(ds.ok());
  EXPECT_EQ(ds.status().code(), StatusCode::kDataLoss);
  EXPECT_EQ(ds.status().message().rfind(
                layout.TransformsPath(1) + ":4: vertex (1, 3): " + image + ": PNG: ", 0),
            0u)
      << ds.status();
  EXPECT_TRUE(ReadUtiasDataset(root).ok()) << "without decoding only presence is checked";
}

TEST(UtiasLayoutTest, StructuralProblemsAreReported) {
  const std::string root = MakeTempDir("structure");
  TestDatasetOptions o;
  o.runs = 2;
  o.frames = 3;
  o.depth = false;
  WriteTestDataset(root, o);
  const UtiasLayout layout(root);
  // A repeat vertex that links to a teach vertex the graph does not have.
  const std::string spatial = layout.TransformsPath(1);
  const std::string original = *ReadFileToString(spatial);
  ASSERT_TRUE(
      WriteFileAtomic(spatial, original + "1,9,0,42,1,0,0,0,0,1,0,0,0,0,1,0,0,0,0,1\n").ok());
  StatusOr<UtiasDataset> a = ReadUtiasDataset(root);
  ASSERT_FALSE(a.ok());
  EXPECT_NE(a.status().message().find(spatial + ":4: vertex (1, 9) links to teach vertex (0, 42)"),
            std::string::npos)
      << a.status();
  // A second row for one vertex.
  ASSERT_TRUE(
      WriteFileAtomic(spatial, original + original.substr(0, original.find('\n') + 1)).ok());
  StatusOr<UtiasDataset> b = ReadUtiasDataset(root);
  ASSERT_FALSE(b.ok());
  EXPECT_NE(b.status().message().find(spatial + ":4: second row for vertex (1, 0)"),
            std::string::npos)
      << b.status();
  ASSERT_TRUE(WriteFileAtomic(spatial, original).ok());
  // Depth required but absent.
  UtiasReadOptions depth;
  depth.require_depth = true;
  StatusOr<UtiasDataset> c = ReadUtiasDataset(root, depth);
  ASSERT_FALSE(c.ok());
  EXPECT_NE(c.status().message().find("missing depth"), std::string::npos) << c.status();
  // No teach run.
  EXPECT_EQ(ReadUtiasDataset(MakeTempDir("empty")).status().code(), StatusCode::kNotFound);
  // A malformed timestamps row.
  ASSERT_TRUE(WriteFileAtomic(layout.TimestampsPath(1), "0,100\n1\n").ok());
  StatusOr<UtiasDataset> d = ReadUtiasDataset(root);
  ASSERT_FALSE(d.ok());
  EXPECT_NE(d.status().message().find(layout.TimestampsPath(1) + ":2: expected at least 2"),
            std::string::npos)
      << d.status();
}

TEST(UtiasLayoutTest, WriterRejectsWrongInput) {
  const std::string root = MakeTempDir("writer");
  DatasetCalibration calib;
  calib.width = 32;
  calib.height = 16;
  StatusOr<UtiasWriter> w = UtiasWriter::Create(root, calib);
  ASSERT_TRUE(w.ok()) << w.status();
  Image small(16, 16, 3);
  EXPECT_EQ(w->WriteStereoPair({0, 0}, small, small).code(), StatusCode::kInvalidArgument);
  FloatImage bad_depth(32, 16, 1.0f);
  bad_depth.at(3, 4) = -2.0f;
  Status s = w->WriteDepth({0, 0}, StereoSide::kLeft, bad_depth);
  EXPECT_NE(s.message().find("pixel (3, 4)"), std::string::npos) << s;
  PoseGraphEdge e = MakeEdge({1, 0}, {2, 0}, SE3());
  EXPECT_NE(w->WriteRunFiles(1, {e}).message().find("spatial edges link to the teach run"),
            std::string::npos);
  calib.stereo.fu = -1;
  EXPECT_FALSE(UtiasWriter::Create(root, calib).ok());
}

TEST(UtiasLayoutTest, DepthFilesAreValidatedOnRead) {
  const std::string dir = MakeTempDir("depth");
  FloatImage d(8, 4, 2.0f);
  d.at(1, 2) = std::numeric_limits<float>::infinity();
  ASSERT_TRUE(WriteFloatImageFile(dir + "/ok.pfm", d).ok());
  StatusOr<FloatImage> ok = ReadDepthFile(dir + "/ok.pfm", 8, 4);
  ASSERT_TRUE(ok.ok()) << ok.status();
  EXPECT_EQ(*ok, d);
  EXPECT_EQ(ReadDepthFile(dir + "/ok.pfm", 8, 5).status().code(), StatusCode::kDataLoss);
  d.at(5, 3) = std::nanf("");
  ASSERT_TRUE(WriteFloatImageFile(dir + "/nan.pfm", d).ok());
  StatusOr<FloatImage> bad = ReadDepthFile(dir + "/nan.pfm", 8, 4);
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("nan.pfm: pixel (5, 3)"), std::string::npos)
      << bad.status();
}

}  // namespace
}  // namespace noctua
