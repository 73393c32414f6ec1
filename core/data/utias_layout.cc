#include "core/data/utias_layout.h"

#include <fmt/format.h>
#include <sys/stat.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <limits>
#include <set>
#include <unordered_map>

#include "core/data/image_codec.h"
#include "core/util/files.h"
#include "core/util/json_fields.h"

namespace noctua {
namespace {

constexpr int kTransformColumns = 20;

bool IsRegularFile(const std::string& path) {
  struct stat st {};
  return ::stat(path.c_str(), &st) == 0 && S_ISREG(st.st_mode);
}

bool IsDirectory(const std::string& path) {
  struct stat st {};
  return ::stat(path.c_str(), &st) == 0 && S_ISDIR(st.st_mode);
}

std::string Location(const std::string& path, int line) {
  return line > 0 ? fmt::format("{}:{}", path, line) : path;
}

// The text's lines without their terminators ("\n" or "\r\n").
std::vector<std::string_view> SplitLines(std::string_view text) {
  std::vector<std::string_view> lines;
  size_t start = 0;
  while (start < text.size()) {
    size_t end = text.find('\n', start);
    if (end == std::string_view::npos) end = text.size();
    std::string_view line = text.substr(start, end - start);
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    lines.push_back(line);
    start = end + 1;
  }
  return lines;
}

std::string_view Trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t')) s.remove_suffix(1);
  return s;
}

// Blank lines and '#' comments (what numpy.loadtxt skips) carry no row.
bool IsContentLine(std::string_view line) {
  std::string_view t = Trim(line);
  return !t.empty() && t.front() != '#';
}

std::vector<std::string_view> SplitFields(std::string_view line) {
  std::vector<std::string_view> fields;
  size_t start = 0;
  while (true) {
    size_t end = line.find(',', start);
    if (end == std::string_view::npos) {
      fields.push_back(Trim(line.substr(start)));
      break;
    }
    fields.push_back(Trim(line.substr(start, end - start)));
    start = end + 1;
  }
  return fields;
}

// A number as strtod reads it, the whole field and nothing else.
bool ParseDouble(std::string_view field, double* out) {
  if (field.empty() || field.size() > 64) return false;
  char buf[65];
  std::memcpy(buf, field.data(), field.size());
  buf[field.size()] = '\0';
  char* end = nullptr;
  errno = 0;
  const double v = std::strtod(buf, &end);
  if (end != buf + field.size()) return false;
  if (errno == ERANGE && std::isfinite(v) && v != 0) return false;
  *out = v;
  return true;
}

// An id column: an integer, also when written as a float ("3.000000e+00", numpy's default).
Status ParseId(std::string_view field, const char* what, int* out) {
  double v = 0;
  if (!ParseDouble(field, &v)) {
    return InvalidArgumentError(fmt::format("{}: \"{}\" is not a number", what, field));
  }
  if (!std::isfinite(v) || v != std::floor(v) || v < 0 || v > std::numeric_limits<int>::max()) {
    return InvalidArgumentError(
        fmt::format("{}: \"{}\" is not a non-negative integer", what, field));
  }
  *out = static_cast<int>(v);
  return Status::Ok();
}

Status ParseInt64(std::string_view field, const char* what, int64_t* out) {
  if (!field.empty() && field.size() < 32) {
    char buf[32];
    std::memcpy(buf, field.data(), field.size());
    buf[field.size()] = '\0';
    char* end = nullptr;
    errno = 0;
    const long long v = std::strtoll(buf, &end, 10);
    if (end == buf + field.size() && errno == 0) {
      *out = v;
      return Status::Ok();
    }
  }
  double d = 0;
  if (ParseDouble(field, &d) && std::isfinite(d) && d == std::floor(d) && std::fabs(d) < 9.2e18) {
    *out = static_cast<int64_t>(d);
    return Status::Ok();
  }
  return InvalidArgumentError(fmt::format("{}: \"{}\" is not an integer", what, field));
}

const char* const kMatrixNames[16] = {"T00", "T01", "T02", "T03", "T10", "T11", "T12", "T13",
                                      "T20", "T21", "T22", "T23", "T30", "T31", "T32", "T33"};

// Checks one edge for the transforms file of `run`; the message has no location.
Status ValidateEdge(const PoseGraphEdge& e, int run, double rotation_tolerance) {
  if (run == kTeachRun) {
    if (e.own.run != kTeachRun || e.other.run != kTeachRun) {
      return InvalidArgumentError(
          fmt::format("temporal edge {} -> {} must join two vertices of the teach run {}",
                      ToString(e.own), ToString(e.other), kTeachRun));
    }
    if (e.own == e.other) {
      return InvalidArgumentError(fmt::format("edge joins vertex {} to itself", ToString(e.own)));
    }
  } else {
    if (e.own.run != run) {
      return InvalidArgumentError(
          fmt::format("row's own run {} differs from the folder's run {}", e.own.run, run));
    }
    if (e.other.run != kTeachRun) {
      return InvalidArgumentError(
          fmt::format("spatial edge of {} names run {}: spatial edges link to the teach run {}",
                      ToString(e.own), e.other.run, kTeachRun));
    }
  }
  for (int i = 0; i < 16; ++i) {
    if (!std::isfinite(e.T_row_major[i])) {
      return InvalidArgumentError(
          fmt::format("{} is not finite ({})", kMatrixNames[i], e.T_row_major[i]));
    }
  }
  StatusOr<SE3> T = SE3::FromRowMajor(e.T_row_major, rotation_tolerance);
  if (!T.ok()) {
    return InvalidArgumentError(fmt::format("transform of edge {} -> {} is not rigid: {}",
                                            ToString(e.own), ToString(e.other),
                                            T.status().message()));
  }
  return Status::Ok();
}

StatusOr<std::vector<std::vector<double>>> ParseNumberTable(const std::string& text,
                                                            const std::string& path) {
  std::vector<std::vector<double>> rows;
  const std::vector<std::string_view> lines = SplitLines(text);
  for (size_t i = 0; i < lines.size(); ++i) {
    if (!IsContentLine(lines[i])) continue;
    const int line = static_cast<int>(i) + 1;
    std::vector<std::string_view> fields = SplitFields(lines[i]);
    std::vector<double> row(fields.size());
    for (size_t c = 0; c < fields.size(); ++c) {
      if (!ParseDouble(fields[c], &row[c])) {
        return InvalidArgumentError(fmt::format("{}: column {}: \"{}\" is not a number",
                                                Location(path, line), c + 1, fields[c]));
      }
    }
    if (!rows.empty() && row.size() != rows.front().size()) {
      return InvalidArgumentError(
          fmt::format("{}: expected {} comma-separated numbers like the first row, got {}",
                      Location(path, line), rows.front().size(), row.size()));
    }
    rows.push_back(std::move(row));
  }
  return rows;
}

StatusOr<std::map<int, int64_t>> ParseTimestamps(const std::string& text, const std::string& path) {
  std::map<int, int64_t> out;
  const std::vector<std::string_view> lines = SplitLines(text);
  for (size_t i = 0; i < lines.size(); ++i) {
    if (!IsContentLine(lines[i])) continue;
    const int line = static_cast<int>(i) + 1;
    std::vector<std::string_view> fields = SplitFields(lines[i]);
    if (fields.size() < 2) {
      return InvalidArgumentError(
          fmt::format("{}: expected at least 2 comma-separated columns (pose, timestamp_ns), "
                      "got {}",
                      Location(path, line), fields.size()));
    }
    int pose = 0;
    int64_t ns = 0;
    Status s = ParseId(fields[0], "pose", &pose);
    if (s.ok()) s = ParseInt64(fields[1], "timestamp_ns", &ns);
    if (!s.ok()) return s.WithContext(Location(path, line));
    if (!out.emplace(pose, ns).second) {
      return InvalidArgumentError(
          fmt::format("{}: second timestamp for pose {}", Location(path, line), pose));
    }
  }
  return out;
}

// The first line at which each vertex appears in a run's transforms rows (for messages).
struct VertexOrigin {
  std::string file;
  int line = 0;
};

Status CheckVertexFiles(const UtiasLayout& layout, VertexId v, const VertexOrigin& origin,
                        const UtiasReadOptions& options, const DatasetCalibration& calibration) {
  if (options.check_images || options.decode_images) {
    for (StereoSide side : {StereoSide::kLeft, StereoSide::kRight}) {
      const std::string path = layout.ImagePath(v, side);
      if (!IsRegularFile(path)) {
        return NotFoundError(fmt::format("{}: vertex {}: missing image {}",
                                         Location(origin.file, origin.line), ToString(v), path));
      }
      if (!options.decode_images) continue;
      StatusOr<Image> image = ReadImageFile(path);
      if (!image.ok()) {
        return image.status().WithContext(
            fmt::format("{}: vertex {}", Location(origin.file, origin.line), ToString(v)));
      }
      if (image->width() != calibration.width || image->height() != calibration.height) {
        return InvalidArgumentError(
            fmt::format("{}: vertex {}: {} is {} x {}, the calibration says {} x {}",
                        Location(origin.file, origin.line), ToString(v), path, image->width(),
                        image->height(), calibration.width, calibration.height));
      }
    }
  }
  const bool require_depth = options.require_depth;
  if (require_depth) {
    const std::string path = layout.DepthPath(v, StereoSide::kLeft);
    if (!IsRegularFile(path)) {
      return NotFoundError(fmt::format("{}: vertex {}: missing depth {}",
                                       Location(origin.file, origin.line), ToString(v), path));
    }
  }
  return Status::Ok();
}

StatusOr<std::vector<int>> ListRuns(const std::string& root) {
  std::vector<int> runs;
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator(root, ec)) {
    const std::string name = entry.path().filename().string();
    if (name.size() != 10 || name.compare(0, 4, "run_") != 0) continue;
    if (!std::all_of(name.begin() + 4, name.end(), [](char c) { return c >= '0' && c <= '9'; })) {
      continue;
    }
    if (!entry.is_directory(ec)) continue;
    runs.push_back(std::atoi(name.c_str() + 4));
  }
  if (ec) return InternalError(fmt::format("list {}: {}", root, ec.message()));
  std::sort(runs.begin(), runs.end());
  return runs;
}

Status MakeDirectoriesRetrying(const std::string& path) {
  if (IsDirectory(path)) return Status::Ok();
  Status s = MakeDirectories(path);
  // Another thread may have created a component between the check and the mkdir.
  if (!s.ok() && IsDirectory(path)) return Status::Ok();
  return s;
}

}  // namespace

std::string ToString(VertexId v) { return fmt::format("({}, {})", v.run, v.pose); }

SE3 PoseGraphEdge::T_other_own() const {
  StatusOr<SE3> T = SE3::FromRowMajor(T_row_major, 1e-2);
  if (T.ok()) return *T;
  const Eigen::Matrix<double, 4, 4, Eigen::RowMajor> M(T_row_major.data());
  return SE3(M.topLeftCorner<3, 3>(), M.topRightCorner<3, 1>());
}

PoseGraphEdge MakeEdge(VertexId own, VertexId other, const SE3& T_other_own) {
  PoseGraphEdge e;
  e.own = own;
  e.other = other;
  e.T_row_major = T_other_own.RowMajor();
  return e;
}

// ---- Calibration ------------------------------------------------------------------------

Status DatasetCalibration::Validate() const {
  NOCTUA_RETURN_IF_ERROR(ValidateImageSize(width, height, 3).WithContext("width x height"));
  NOCTUA_RETURN_IF_ERROR(stereo.Validate());
  return Mounting().status();
}

StatusOr<CameraMounting> DatasetCalibration::Mounting() const {
  if (T_sv.size() != 16) {
    return InvalidArgumentError(
        fmt::format("T_sv: expected 16 numbers (row-major 4 x 4), got {}", T_sv.size()));
  }
  std::array<double, 16> m{};
  std::copy(T_sv.begin(), T_sv.end(), m.begin());
  StatusOr<SE3> T = SE3::FromRowMajor(m, 1e-4);
  if (!T.ok()) return T.status().WithContext("T_sv");
  return CameraMounting(*T);
}

void DatasetCalibration::VisitFields(FieldVisitor& v) {
  v.Field("width", width, "image width (pixels) of every image in the dataset");
  v.Field("height", height, "image height (pixels)");
  stereo.VisitFields(v);
  v.Field("T_sv", T_sv, "vehicle-to-left-camera transform, row-major 4 x 4 (p_s = T_sv p_v)");
}

StatusOr<DatasetCalibration> ReadCalibrationFile(const std::string& path) {
  NOCTUA_ASSIGN_OR_RETURN(std::string text, ReadFileToString(path));
  DatasetCalibration c;
  NOCTUA_RETURN_IF_ERROR(ReadJsonFields(text, path, &c));
  NOCTUA_RETURN_IF_ERROR(c.Validate().WithContext(path));
  return c;
}

// ---- Paths ------------------------------------------------------------------------------

UtiasLayout::UtiasLayout(std::string root) : root_(std::move(root)) {
  while (root_.size() > 1 && root_.back() == '/') root_.pop_back();
}

std::string UtiasLayout::RunDirectory(int run) const {
  return fmt::format("{}/run_{:06d}", root_, run);
}

std::string UtiasLayout::ImagePath(VertexId v, StereoSide side) const {
  return fmt::format("{}/images/{}/{:06d}.png", RunDirectory(v.run),
                     side == StereoSide::kLeft ? "left" : "right", v.pose);
}

std::string UtiasLayout::DepthPath(VertexId v, StereoSide side) const {
  return fmt::format("{}/depth/{}/{:06d}.pfm", RunDirectory(v.run),
                     side == StereoSide::kLeft ? "left" : "right", v.pose);
}

std::string UtiasLayout::TransformsPath(int run) const {
  return RunDirectory(run) +
         (run == kTeachRun ? "/transforms_temporal.txt" : "/transforms_spatial.txt");
}

std::string UtiasLayout::TimestampsPath(int run) const {
  return RunDirectory(run) + "/timestamps_images.txt";
}

std::string UtiasLayout::GpsPath(int run) const { return RunDirectory(run) + "/gps.txt"; }

std::string UtiasLayout::CalibrationPath() const { return root_ + "/calibration.json"; }

// ---- Numbers ----------------------------------------------------------------------------

std::string FormatRoundTrip(double x) {
  if (x == 0) return std::signbit(x) ? "-0" : "0";
  char buf[40];
  for (int precision = 15; precision <= 17; ++precision) {
    std::snprintf(buf, sizeof(buf), "%.*g", precision, x);
    if (precision == 17 || std::strtod(buf, nullptr) == x) break;
  }
  return buf;
}

// ---- Transforms files -------------------------------------------------------------------

StatusOr<std::vector<PoseGraphEdge>> ParseTransformsFile(const std::string& text,
                                                         const std::string& path, int run,
                                                         double rotation_tolerance) {
  std::vector<PoseGraphEdge> edges;
  const std::vector<std::string_view> lines = SplitLines(text);
  for (size_t i = 0; i < lines.size(); ++i) {
    if (!IsContentLine(lines[i])) continue;
    const int line = static_cast<int>(i) + 1;
    const std::string where = Location(path, line);
    std::vector<std::string_view> fields = SplitFields(lines[i]);
    if (fields.size() != kTransformColumns) {
      return InvalidArgumentError(fmt::format(
          "{}: expected {} comma-separated numbers (run, pose, other_run, other_pose, 16 of a "
          "row-major 4 x 4), got {}",
          where, kTransformColumns, fields.size()));
    }
    PoseGraphEdge e;
    e.file = path;
    e.line = line;
    Status s = ParseId(fields[0], "run", &e.own.run);
    if (s.ok()) s = ParseId(fields[1], "pose", &e.own.pose);
    if (s.ok()) s = ParseId(fields[2], "other_run", &e.other.run);
    if (s.ok()) s = ParseId(fields[3], "other_pose", &e.other.pose);
    if (!s.ok()) return s.WithContext(where);
    for (int k = 0; k < 16; ++k) {
      if (!ParseDouble(fields[4 + k], &e.T_row_major[k])) {
        return InvalidArgumentError(fmt::format("{}: {} (column {}): \"{}\" is not a number", where,
                                                kMatrixNames[k], 5 + k, fields[4 + k]));
      }
    }
    NOCTUA_RETURN_IF_ERROR(ValidateEdge(e, run, rotation_tolerance).WithContext(where));
    edges.push_back(std::move(e));
  }
  return edges;
}

std::string FormatTransformsFile(const std::vector<PoseGraphEdge>& edges) {
  std::string out;
  out.reserve(edges.size() * 300);
  for (const PoseGraphEdge& e : edges) {
    out += fmt::format("{},{},{},{}", e.own.run, e.own.pose, e.other.run, e.other.pose);
    for (double x : e.T_row_major) {
      out += ',';
      out += FormatRoundTrip(x);
    }
    out += '\n';
  }
  return out;
}

// ---- Reader -----------------------------------------------------------------------------

const RunData* UtiasDataset::FindRun(int run) const {
  auto it = std::lower_bound(runs.begin(), runs.end(), run,
                             [](const RunData& r, int id) { return r.run < id; });
  return it != runs.end() && it->run == run ? &*it : nullptr;
}

std::vector<PoseGraphEdge> UtiasDataset::AllEdges() const {
  std::vector<PoseGraphEdge> all;
  for (const RunData& r : runs) all.insert(all.end(), r.edges.begin(), r.edges.end());
  return all;
}

StatusOr<UtiasDataset> ReadUtiasDataset(const std::string& root, const UtiasReadOptions& options) {
  if (!IsDirectory(root)) {
    return NotFoundError(fmt::format("dataset root {} is not a directory", root));
  }
  UtiasDataset ds;
  ds.layout = UtiasLayout(root);
  const UtiasLayout& layout = ds.layout;
  if (IsRegularFile(layout.CalibrationPath())) {
    NOCTUA_ASSIGN_OR_RETURN(ds.calibration, ReadCalibrationFile(layout.CalibrationPath()));
    ds.calibration_from_file = true;
  } else {
    NOCTUA_RETURN_IF_ERROR(
        options.fallback_calibration.Validate().WithContext("fallback calibration"));
    ds.calibration = options.fallback_calibration;
  }

  std::vector<int> runs;
  if (options.runs.empty()) {
    NOCTUA_ASSIGN_OR_RETURN(runs, ListRuns(layout.root()));
  } else {
    runs = options.runs;
    runs.push_back(kTeachRun);
    std::sort(runs.begin(), runs.end());
    runs.erase(std::unique(runs.begin(), runs.end()), runs.end());
    for (int run : runs) {
      if (!IsDirectory(layout.RunDirectory(run))) {
        return NotFoundError(
            fmt::format("run {} requested but {} does not exist", run, layout.RunDirectory(run)));
      }
    }
  }
  if (runs.empty() || runs.front() != kTeachRun) {
    return NotFoundError(
        fmt::format("{}: no teach run folder {}", root, layout.RunDirectory(kTeachRun)));
  }

  std::set<int> teach_poses;
  for (int run : runs) {
    RunData rd;
    rd.run = run;
    const std::string tpath = layout.TransformsPath(run);
    if (!IsRegularFile(tpath)) {
      return NotFoundError(fmt::format("run {}: missing {}", run, tpath));
    }
    NOCTUA_ASSIGN_OR_RETURN(std::string text, ReadFileToString(tpath));
    NOCTUA_ASSIGN_OR_RETURN(rd.edges,
                            ParseTransformsFile(text, tpath, run, options.rotation_tolerance));
    if (rd.edges.empty()) {
      return InvalidArgumentError(fmt::format("{}: no rows", tpath));
    }
    // Vertices, each with the first row that names it; one row per own vertex.
    std::map<int, VertexOrigin> origin;
    std::unordered_map<int, int> own_line;
    for (const PoseGraphEdge& e : rd.edges) {
      auto [it, inserted] = own_line.emplace(e.own.pose, e.line);
      if (!inserted) {
        return InvalidArgumentError(
            fmt::format("{}: second row for vertex {} (the first is on line {})",
                        Location(tpath, e.line), ToString(e.own), it->second));
      }
      origin.emplace(e.own.pose, VertexOrigin{tpath, e.line});
      if (run == kTeachRun) {
        origin.emplace(e.other.pose, VertexOrigin{tpath, e.line});
      } else if (teach_poses.count(e.other.pose) == 0) {
        return InvalidArgumentError(
            fmt::format("{}: vertex {} links to teach vertex {}, which {} does not contain",
                        Location(tpath, e.line), ToString(e.own), ToString(e.other),
                        layout.TransformsPath(kTeachRun)));
      }
    }
    for (const auto& [pose, o] : origin) {
      rd.poses.push_back(pose);
      if (run == kTeachRun) teach_poses.insert(pose);
      NOCTUA_RETURN_IF_ERROR(
          CheckVertexFiles(layout, VertexId{run, pose}, o, options, ds.calibration));
    }
    rd.has_depth = options.require_depth;
    if (!rd.has_depth && IsDirectory(layout.RunDirectory(run) + "/depth/left")) {
      rd.has_depth = std::all_of(rd.poses.begin(), rd.poses.end(), [&](int pose) {
        return IsRegularFile(layout.DepthPath(VertexId{run, pose}, StereoSide::kLeft));
      });
    }
    if (IsRegularFile(layout.TimestampsPath(run))) {
      NOCTUA_ASSIGN_OR_RETURN(std::string ts, ReadFileToString(layout.TimestampsPath(run)));
      NOCTUA_ASSIGN_OR_RETURN(rd.timestamps_ns, ParseTimestamps(ts, layout.TimestampsPath(run)));
    }
    if (IsRegularFile(layout.GpsPath(run))) {
      NOCTUA_ASSIGN_OR_RETURN(std::string gps, ReadFileToString(layout.GpsPath(run)));
      NOCTUA_ASSIGN_OR_RETURN(rd.gps, ParseNumberTable(gps, layout.GpsPath(run)));
    }
    ds.runs.push_back(std::move(rd));
  }
  return ds;
}

StatusOr<FloatImage> ReadDepthFile(const std::string& path, int width, int height) {
  NOCTUA_ASSIGN_OR_RETURN(FloatImage depth, ReadFloatImageFile(path));
  if (depth.width() != width || depth.height() != height) {
    return DataLossError(fmt::format("{}: depth is {} x {}, expected {} x {}", path, depth.width(),
                                     depth.height(), width, height));
  }
  for (int y = 0; y < height; ++y) {
    const float* row = depth.row(y);
    for (int x = 0; x < width; ++x) {
      const float z = row[x];
      if (!(z > 0)) {  // NaN, zero and negative
        return DataLossError(fmt::format(
            "{}: pixel ({}, {}): depth {} (must be > 0, or +inf for no surface)", path, x, y, z));
      }
    }
  }
  return depth;
}

// ---- Writer -----------------------------------------------------------------------------

StatusOr<UtiasWriter> UtiasWriter::Create(const std::string& root,
                                          const DatasetCalibration& calibration) {
  NOCTUA_RETURN_IF_ERROR(calibration.Validate().WithContext("calibration"));
  NOCTUA_RETURN_IF_ERROR(MakeDirectoriesRetrying(root));
  UtiasWriter writer{UtiasLayout(root), calibration};
  NOCTUA_RETURN_IF_ERROR(
      WriteFileAtomic(writer.layout_.CalibrationPath(), WriteJsonFields(calibration)));
  return writer;
}

Status UtiasWriter::WriteStereoPair(VertexId v, const Image& left, const Image& right,
                                    int png_compression_level) const {
  for (const Image* im : {&left, &right}) {
    if (im->width() != calibration_.width || im->height() != calibration_.height ||
        (im->channels() != 3 && im->channels() != 1)) {
      return InvalidArgumentError(fmt::format(
          "vertex {}: {} image is {} x {} x {}, the calibration says {} x {} (1 or 3 channels)",
          ToString(v), im == &left ? "left" : "right", im->width(), im->height(), im->channels(),
          calibration_.width, calibration_.height));
    }
  }
  ImageWriteOptions o;
  o.png_compression_level = png_compression_level;
  for (StereoSide side : {StereoSide::kLeft, StereoSide::kRight}) {
    const std::string path = layout_.ImagePath(v, side);
    NOCTUA_RETURN_IF_ERROR(
        MakeDirectoriesRetrying(std::filesystem::path(path).parent_path().string()));
    NOCTUA_RETURN_IF_ERROR(WriteImageFile(path, side == StereoSide::kLeft ? left : right, o));
  }
  return Status::Ok();
}

Status UtiasWriter::WriteDepth(VertexId v, StereoSide side, const FloatImage& depth) const {
  const std::string path = layout_.DepthPath(v, side);
  if (depth.width() != calibration_.width || depth.height() != calibration_.height) {
    return InvalidArgumentError(fmt::format("{}: depth is {} x {}, the calibration says {} x {}",
                                            path, depth.width(), depth.height(), calibration_.width,
                                            calibration_.height));
  }
  for (int y = 0; y < depth.height(); ++y) {
    for (int x = 0; x < depth.width(); ++x) {
      if (!(depth.at(x, y) > 0)) {
        return InvalidArgumentError(
            fmt::format("{}: pixel ({}, {}): depth {} (must be > 0, or +inf for no surface)", path,
                        x, y, depth.at(x, y)));
      }
    }
  }
  NOCTUA_RETURN_IF_ERROR(
      MakeDirectoriesRetrying(std::filesystem::path(path).parent_path().string()));
  return WriteFloatImageFile(path, depth);
}

Status UtiasWriter::WriteRunFiles(int run, const std::vector<PoseGraphEdge>& edges,
                                  const std::map<int, int64_t>& timestamps_ns) const {
  const std::string tpath = layout_.TransformsPath(run);
  if (edges.empty()) return InvalidArgumentError(fmt::format("{}: no edges to write", tpath));
  std::set<int> own;
  for (size_t i = 0; i < edges.size(); ++i) {
    NOCTUA_RETURN_IF_ERROR(
        ValidateEdge(edges[i], run, 1e-6).WithContext(fmt::format("{}: row {}", tpath, i + 1)));
    if (!own.insert(edges[i].own.pose).second) {
      return InvalidArgumentError(fmt::format("{}: row {}: second row for vertex {}", tpath, i + 1,
                                              ToString(edges[i].own)));
    }
  }
  NOCTUA_RETURN_IF_ERROR(MakeDirectoriesRetrying(layout_.RunDirectory(run)));
  NOCTUA_RETURN_IF_ERROR(WriteFileAtomic(tpath, FormatTransformsFile(edges)));
  if (!timestamps_ns.empty()) {
    std::string text;
    for (const auto& [pose, ns] : timestamps_ns) text += fmt::format("{},{}\n", pose, ns);
    NOCTUA_RETURN_IF_ERROR(WriteFileAtomic(layout_.TimestampsPath(run), text));
  }
  return Status::Ok();
}

Status UtiasWriter::WriteGps(int run, const std::vector<std::vector<double>>& rows) const {
  std::string text;
  for (const std::vector<double>& row : rows) {
    for (size_t i = 0; i < row.size(); ++i) {
      if (i > 0) text += ',';
      text += FormatRoundTrip(row[i]);
    }
    text += '\n';
  }
  NOCTUA_RETURN_IF_ERROR(MakeDirectoriesRetrying(layout_.RunDirectory(run)));
  return WriteFileAtomic(layout_.GpsPath(run), text);
}

}  // namespace noctua
