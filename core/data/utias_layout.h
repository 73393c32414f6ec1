// The UTIAS VT&R dataset layout (UTIAS In-the-Dark, UTIAS Multiseason; docs/data.md, The
// UTIAS layout), read and written through one code path, for the real data and for rendered
// worlds alike.
//
//   <root>/calibration.json                      Noctua's calibration file (below); optional for
//                                                the real data, which ships none
//   <root>/run_%06d/images/left/%06d.png         rectified stereo pair of vertex (run, pose)
//   <root>/run_%06d/images/right/%06d.png
//   <root>/run_000000/transforms_temporal.txt    teach-to-teach edges (run 0 is the teach run)
//   <root>/run_%06d/transforms_spatial.txt       every other run: its vertices to teach vertices
//   <root>/run_%06d/timestamps_images.txt        optional: "pose,timestamp_ns" per row
//   <root>/run_%06d/gps.txt                      optional: kept as a table of numbers
//   <root>/run_%06d/depth/left/%06d.pfm          rendered data only: ground-truth depth
//   <root>/run_%06d/depth/right/%06d.pfm         (optional, same format)
//
// Transforms files. Each row is comma separated, 20 numbers:
//   run, pose, other_run, other_pose, T00, T01, T02, T03, T10, ..., T33
// The 4 x 4 matrix (row-major) is T_other_own in VEHICLE frames (x forward, y left, z up): it
// maps the coordinates of a point in the frame of the row's own vertex (run, pose) into the
// frame of the vertex the row names (other_run, other_pose):
//   p_other = T * p_own.
// Equivalently it is the pose of the own vertex expressed in the other vertex's frame.
// Example: the temporal row (0, 7, 0, 8, T) of a vehicle that drove 1 m straight ahead from
// vertex 7 to vertex 8 has T = [[1,0,0,-1],[0,1,0,0],[0,0,1,0],[0,0,0,1]]: vertex 7's origin
// lies 1 m behind vertex 8. A spatial row (r, p, 0, q, T) of a repeat vertex 0.5 m to the left
// of teach vertex q has translation (0, 0.5, 0). (This is the public vtr-dataset-tools'
// reading: a row's transform takes its own vertex to the "next" vertex it names.)
// Writers emit every number with the shortest representation that round-trips ("%.17g"
// precision), so read(write(x)) == x bit for bit.
//
// timestamps_images.txt: "pose,timestamp_ns" per row (UNIX time in nanoseconds; further
// columns, which some releases have, are ignored). gps.txt: Noctua does not interpret GPS; the
// reader checks that it is a rectangular comma-separated table of numbers and keeps it.
//
// calibration.json (Noctua's own; JSON, strict, every field optional over the defaults):
//   {"width": 512, "height": 384, "fu": 387.777, "fv": 387.777, "cu": 257.446,
//    "cv": 197.718, "baseline": 0.239965, "T_sv": [16 numbers, row-major]}
// width x height is the size of every image; fu..baseline the rectified stereo intrinsics
// (core/geometry/stereo_camera.h); T_sv the camera mounting (p_s = T_sv p_v, frames.h).
// Without the file the reader uses the caller's fallback (the In-the-Dark values by default).
//
// Depth files (rendered data): PFM float32 (image_codec.h), the size of the image, each value
// the depth z (metres, along the optical axis of that camera, NOT the ray length) of the
// surface seen at the pixel centre; +infinity where the ray hits nothing (sky). Disparity is
// fu * baseline / z (0 for the sky).
//
// Thread-safety: UtiasLayout and UtiasDataset are immutable values after construction.
// UtiasWriter's image and depth writers may be called concurrently for different vertices;
// WriteRunFiles and WriteCalibration must not race with each other for the same run.
#ifndef NOCTUA_CORE_DATA_UTIAS_LAYOUT_H_
#define NOCTUA_CORE_DATA_UTIAS_LAYOUT_H_

#include <array>
#include <cstdint>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "core/data/image.h"
#include "core/geometry/frames.h"
#include "core/geometry/se3.h"
#include "core/geometry/stereo_camera.h"
#include "core/util/fields.h"
#include "core/util/status.h"

namespace noctua {

// The teach (map) run of every UTIAS dataset.
inline constexpr int kTeachRun = 0;

// A keyframe of the pose graph: (run, pose).
struct VertexId {
  int run = 0;
  int pose = 0;

  friend bool operator==(VertexId a, VertexId b) { return a.run == b.run && a.pose == b.pose; }
  friend bool operator!=(VertexId a, VertexId b) { return !(a == b); }
  friend bool operator<(VertexId a, VertexId b) {
    return a.run != b.run ? a.run < b.run : a.pose < b.pose;
  }
};
std::string ToString(VertexId v);  // "(3, 120)"

struct VertexIdHash {
  size_t operator()(VertexId v) const {
    return std::hash<int64_t>()((static_cast<int64_t>(v.run) << 32) ^
                                static_cast<uint32_t>(v.pose));
  }
};

enum class StereoSide { kLeft, kRight };

// One row of a transforms file.
struct PoseGraphEdge {
  VertexId own;    // columns 1-2: the row's own vertex
  VertexId other;  // columns 3-4: the vertex it names
  // Columns 5-20 exactly as written: T_other_own (p_other = T p_own), vehicle frames.
  std::array<double, 16> T_row_major{};

  // The transform as an SE3 (rotation re-orthonormalised). Only for validated edges.
  SE3 T_other_own() const;
  // Where the row came from (file path, 1-based line); empty / 0 for edges built in memory.
  std::string file;
  int line = 0;
};

// An edge from an SE3: T_other_own = T.
PoseGraphEdge MakeEdge(VertexId own, VertexId other, const SE3& T_other_own);

// The dataset-wide calibration (calibration.json).
struct DatasetCalibration {
  int width = 512;
  int height = 384;
  StereoCalibration stereo;  // In-the-Dark by default
  std::vector<double> T_sv =
      std::vector<double>(std::begin(kInTheDarkTsvRowMajor), std::end(kInTheDarkTsvRowMajor));

  // Sizes, intrinsics and T_sv (a rigid transform within 1e-4). INVALID_ARGUMENT naming the
  // field.
  Status Validate() const;
  StatusOr<CameraMounting> Mounting() const;
  void VisitFields(FieldVisitor& v);  // flat: width, height, fu, fv, cu, cv, baseline, T_sv
};

// Paths of the layout under one root. Pure string formatting; touches no file.
class UtiasLayout {
 public:
  explicit UtiasLayout(std::string root);

  const std::string& root() const { return root_; }
  std::string RunDirectory(int run) const;                   // <root>/run_000003
  std::string ImagePath(VertexId v, StereoSide side) const;  // .../images/left/000120.png
  std::string DepthPath(VertexId v, StereoSide side) const;  // .../depth/left/000120.pfm
  // transforms_temporal.txt for the teach run, transforms_spatial.txt for the others.
  std::string TransformsPath(int run) const;
  std::string TimestampsPath(int run) const;
  std::string GpsPath(int run) const;
  std::string CalibrationPath() const;

 private:
  std::string root_;
};

// Everything read from one run folder.
struct RunData {
  int run = 0;
  std::vector<PoseGraphEdge> edges;      // in file order
  std::vector<int> poses;                // poses of this run's vertices, ascending
  std::map<int, int64_t> timestamps_ns;  // pose -> image time; empty without the file
  std::vector<std::vector<double>> gps;  // rows of gps.txt; empty without the file
  bool has_depth = false;                // depth/left exists for every vertex
};

struct UtiasReadOptions {
  // Runs to read; empty: every run_%06d folder under the root. The teach run is always read.
  std::vector<int> runs;
  // Checks that both images of every vertex exist (a stat per file).
  bool check_images = true;
  // Decodes both images of every vertex and checks their size against the calibration (slow:
  // a full PNG decode per image; `noctua data check --decode`). Errors name the row and file.
  bool decode_images = false;
  // Requires depth/left/%06d.pfm for every vertex (the disparity-error command).
  bool require_depth = false;
  // Rotation blocks must satisfy |R^T R - I| and |det R - 1| below this.
  double rotation_tolerance = 1e-4;
  // Used when <root>/calibration.json is absent (the real data).
  DatasetCalibration fallback_calibration;
};

struct UtiasDataset {
  UtiasLayout layout{""};
  DatasetCalibration calibration;
  bool calibration_from_file = false;
  std::vector<RunData> runs;  // ascending run id; runs[0] is the teach run

  const RunData* FindRun(int run) const;  // nullptr when absent
  std::vector<PoseGraphEdge> AllEdges() const;
};

// Reads and validates a dataset. Errors (INVALID_ARGUMENT for malformed content, NOT_FOUND for
// missing files) name the file, and the line for row problems:
//   ".../run_000002/transforms_spatial.txt:17: expected 20 comma-separated numbers, got 19"
//   ".../run_000002/transforms_spatial.txt:17: vertex (2, 16): missing image .../left/000016.png"
// Checked: column counts, integers where ids are, finite numbers, a rigid 4 x 4 (rotation,
// bottom row), rows of the right run (temporal: teach to teach; spatial: this run to the
// teach run), repeat vertices linked to teach vertices that exist, no duplicate rows, images
// (and depth) present.
StatusOr<UtiasDataset> ReadUtiasDataset(const std::string& root,
                                        const UtiasReadOptions& options = {});

// Parses one transforms file's text (`path` names it in errors, `run` is the folder's run).
StatusOr<std::vector<PoseGraphEdge>> ParseTransformsFile(const std::string& text,
                                                         const std::string& path, int run,
                                                         double rotation_tolerance = 1e-4);
// The text of a transforms file: one row per edge, numbers at round-trip precision.
std::string FormatTransformsFile(const std::vector<PoseGraphEdge>& edges);

// Reads calibration.json strictly (unknown fields are errors) and validates.
StatusOr<DatasetCalibration> ReadCalibrationFile(const std::string& path);

// Writes a dataset in the layout. Typical use by a renderer:
//   NOCTUA_ASSIGN_OR_RETURN(UtiasWriter w, UtiasWriter::Create(out_dir, calibration));
//   ... w.WriteStereoPair(v, left, right); w.WriteDepth(v, StereoSide::kLeft, depth); ...
//   w.WriteRunFiles(run, edges, timestamps);
class UtiasWriter {
 public:
  // Creates <root> if needed and writes calibration.json (after Validate()).
  static StatusOr<UtiasWriter> Create(const std::string& root,
                                      const DatasetCalibration& calibration);

  const UtiasLayout& layout() const { return layout_; }
  const DatasetCalibration& calibration() const { return calibration_; }

  // Writes both PNGs of a vertex (creating the run's image folders). The images must be
  // 3-channel (or 1-channel grey) of the calibration's size: INVALID_ARGUMENT otherwise.
  Status WriteStereoPair(VertexId v, const Image& left, const Image& right,
                         int png_compression_level = 3) const;
  // Writes a depth image (calibration size; values > 0 or +inf).
  Status WriteDepth(VertexId v, StereoSide side, const FloatImage& depth) const;
  // Writes the run's transforms file (temporal for the teach run, spatial otherwise) and,
  // when given, timestamps_images.txt. Validates the rows as the reader does (right runs,
  // finite rigid transforms) before writing anything.
  Status WriteRunFiles(int run, const std::vector<PoseGraphEdge>& edges,
                       const std::map<int, int64_t>& timestamps_ns = {}) const;
  // gps.txt as a table of numbers (round-trip precision).
  Status WriteGps(int run, const std::vector<std::vector<double>>& rows) const;

 private:
  UtiasWriter(UtiasLayout layout, DatasetCalibration calibration)
      : layout_(std::move(layout)), calibration_(std::move(calibration)) {}
  UtiasLayout layout_;
  DatasetCalibration calibration_;
};

// Reads a depth file and checks it: the expected size, every value > 0 (finite) or +inf.
// DATA_LOSS naming the file and the first bad pixel otherwise.
StatusOr<FloatImage> ReadDepthFile(const std::string& path, int width, int height);

// Shortest decimal text that parses back to exactly `x` ("%.17g" at most).
std::string FormatRoundTrip(double x);

}  // namespace noctua

#endif  // NOCTUA_CORE_DATA_UTIAS_LAYOUT_H_
