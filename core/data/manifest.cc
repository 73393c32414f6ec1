#include "core/data/manifest.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <set>

#include "core/data/sha256.h"
#include "core/util/files.h"
#include "core/util/json_fields.h"

namespace noctua {
namespace {

constexpr char kMagic[] = "noctua-manifest 1";

std::string RunList(const std::vector<int>& runs) {
  return fmt::format("{}", fmt::join(runs, ","));
}

std::vector<std::string_view> SplitText(std::string_view s, char sep) {
  std::vector<std::string_view> out;
  size_t start = 0;
  while (true) {
    size_t end = s.find(sep, start);
    out.push_back(s.substr(start, end == std::string_view::npos ? end : end - start));
    if (end == std::string_view::npos) break;
    start = end + 1;
  }
  return out;
}

bool ParseLong(std::string_view s, int64_t* out) {
  if (s.empty() || s.size() > 24) return false;
  char buf[32];
  std::memcpy(buf, s.data(), s.size());
  buf[s.size()] = '\0';
  char* end = nullptr;
  errno = 0;
  const long long v = std::strtoll(buf, &end, 10);
  if (errno != 0 || end != buf + s.size()) return false;
  *out = v;
  return true;
}

bool ParseNumber(std::string_view s, double* out) {
  if (s.empty() || s.size() > 40) return false;
  char buf[48];
  std::memcpy(buf, s.data(), s.size());
  buf[s.size()] = '\0';
  char* end = nullptr;
  *out = std::strtod(buf, &end);
  return end == buf + s.size() && std::isfinite(*out);
}

bool ParseRunList(std::string_view s, std::vector<int>* out) {
  out->clear();
  if (s.empty()) return true;
  for (std::string_view f : SplitText(s, ',')) {
    int64_t v;
    if (!ParseLong(f, &v) || v < 0 || v > INT32_MAX) return false;
    out->push_back(static_cast<int>(v));
  }
  return true;
}

}  // namespace

std::string DatasetFingerprint(const UtiasDataset& dataset) {
  Sha256 h;
  for (const RunData& r : dataset.runs) {
    h.Update(fmt::format("run {}\n", r.run));
    h.Update(FormatTransformsFile(r.edges));
  }
  h.Update(WriteJsonFields(dataset.calibration));
  return h.FinishHex();
}

Manifest MakeManifest(const UtiasDataset& dataset, const PairOptions& options,
                      const SampledPairs& pairs) {
  Manifest m;
  m.dataset_root = dataset.layout.root();
  m.dataset_sha256 = DatasetFingerprint(dataset);
  m.plan = pairs.plan;
  m.seed = options.seed;
  m.max_topological_distance = options.max_topological_distance;
  m.train = pairs.train;
  m.test = pairs.test;
  return m;
}

std::string FormatManifest(const Manifest& m) {
  std::string out;
  out.reserve((m.train.size() + m.test.size()) * 330 + 512);
  out += kMagic;
  out += '\n';
  out += fmt::format("dataset {}\n", m.dataset_root);
  out += fmt::format("dataset_sha256 {}\n", m.dataset_sha256);
  out += fmt::format("reference_run {}\n", m.plan.reference_run);
  out += fmt::format("train_runs {}\n", RunList(m.plan.train_runs));
  out += fmt::format("test_runs {}\n", RunList(m.plan.test_runs));
  out += fmt::format("seed {}\n", m.seed);
  out += fmt::format("max_topological_distance {}\n", m.max_topological_distance);
  out += "# split,id,source_run,source_pose,target_run,target_pose,T_ts (16 numbers, row-major)\n";
  for (Split split : {Split::kTrain, Split::kTest}) {
    for (const Sample& s : m.samples(split)) {
      out += fmt::format("{},{},{},{},{},{}", SplitName(split), s.id, s.source.run, s.source.pose,
                         s.target.run, s.target.pose);
      for (double x : s.T_ts.se3().RowMajor()) {
        out += ',';
        out += FormatRoundTrip(x);
      }
      out += '\n';
    }
  }
  out += fmt::format("sha256 {}\n", Sha256Hex(out));
  return out;
}

StatusOr<Manifest> ParseManifest(const std::string& text, const std::string& path) {
  // The checksum line closes the file; everything before it is hashed.
  size_t body_end = text.size();
  if (body_end > 0 && text[body_end - 1] == '\n') --body_end;
  const size_t last_line = text.rfind('\n', body_end == 0 ? 0 : body_end - 1);
  const size_t sum_start = last_line == std::string::npos ? 0 : last_line + 1;
  const std::string_view sum_line(text.data() + sum_start, body_end - sum_start);
  int total_lines = 1;
  for (size_t i = 0; i < sum_start; ++i) total_lines += text[i] == '\n';
  if (sum_line.substr(0, 7) != "sha256 " || sum_line.size() != 7 + 64) {
    return DataLossError(fmt::format("{}:{}: missing closing \"sha256 <hex>\" line (truncated?)",
                                     path, total_lines));
  }
  const std::string body = text.substr(0, sum_start);
  const std::string actual = Sha256Hex(body);
  if (sum_line.substr(7) != actual) {
    return DataLossError(fmt::format("{}:{}: checksum mismatch: file says {}, content hashes to {}",
                                     path, total_lines, sum_line.substr(7), actual));
  }

  Manifest m;
  std::set<int64_t> ids;
  std::set<std::string> keys;
  const std::vector<std::string_view> lines = SplitText(std::string_view(body), '\n');
  for (size_t i = 0; i < lines.size(); ++i) {
    const std::string_view line = lines[i];
    const std::string where = fmt::format("{}:{}", path, i + 1);
    if (i == 0) {
      if (line != kMagic) {
        return InvalidArgumentError(
            fmt::format("{}: expected \"{}\" (not a Noctua manifest?)", where, kMagic));
      }
      continue;
    }
    if (line.empty() || line.front() == '#') continue;
    if (line.rfind("train,", 0) == 0 || line.rfind("test,", 0) == 0) {
      const std::vector<std::string_view> f = SplitText(line, ',');
      if (f.size() != 22) {
        return InvalidArgumentError(
            fmt::format("{}: expected 22 comma-separated fields (split, id, 4 vertex ids, 16 "
                        "numbers), got {}",
                        where, f.size()));
      }
      Sample s;
      int64_t v[5];
      for (int k = 0; k < 5; ++k) {
        if (!ParseLong(f[1 + k], &v[k]) || v[k] < 0 || (k > 0 && v[k] > INT32_MAX)) {
          return InvalidArgumentError(fmt::format(
              "{}: field {}: \"{}\" is not a non-negative integer", where, 2 + k, f[1 + k]));
        }
      }
      s.id = v[0];
      s.source = VertexId{static_cast<int>(v[1]), static_cast<int>(v[2])};
      s.target = VertexId{static_cast<int>(v[3]), static_cast<int>(v[4])};
      std::array<double, 16> T{};
      for (int k = 0; k < 16; ++k) {
        if (!ParseNumber(f[6 + k], &T[k])) {
          return InvalidArgumentError(
              fmt::format("{}: field {}: \"{}\" is not a finite number", where, 7 + k, f[6 + k]));
        }
      }
      StatusOr<SE3> se3 = SE3::FromRowMajor(T, 1e-6);
      if (!se3.ok()) return se3.status().WithContext(where + ": T_ts");
      // Keep the written numbers exactly (FromRowMajor re-orthonormalises).
      const Eigen::Matrix<double, 4, 4, Eigen::RowMajor> M(T.data());
      s.T_ts = RelativePose(SE3(M.topLeftCorner<3, 3>(), M.topRightCorner<3, 1>()));
      if (!ids.insert(s.id).second) {
        return InvalidArgumentError(fmt::format("{}: duplicate sample id {}", where, s.id));
      }
      const std::string key = ToString(s.source) + ToString(s.target);
      if (!keys.insert(key).second) {
        return InvalidArgumentError(fmt::format("{}: pair {} -> {} appears twice", where,
                                                ToString(s.source), ToString(s.target)));
      }
      (f[0] == "train" ? m.train : m.test).push_back(s);
      continue;
    }
    const size_t space = line.find(' ');
    const std::string_view key = line.substr(0, space);
    const std::string_view value =
        space == std::string_view::npos ? std::string_view() : line.substr(space + 1);
    int64_t number = 0;
    bool ok = true;
    if (key == "dataset") {
      m.dataset_root = std::string(value);
    } else if (key == "dataset_sha256") {
      m.dataset_sha256 = std::string(value);
    } else if (key == "reference_run") {
      ok = ParseLong(value, &number) && number >= 0 && number <= INT32_MAX;
      m.plan.reference_run = static_cast<int>(number);
    } else if (key == "train_runs") {
      ok = ParseRunList(value, &m.plan.train_runs);
    } else if (key == "test_runs") {
      ok = ParseRunList(value, &m.plan.test_runs);
    } else if (key == "seed") {
      ok = ParseLong(value, &m.seed);
    } else if (key == "max_topological_distance") {
      ok = ParseLong(value, &number) && number >= 1 && number <= INT32_MAX;
      m.max_topological_distance = static_cast<int>(number);
    } else {
      return InvalidArgumentError(fmt::format("{}: unknown line \"{}\"", where, line));
    }
    if (!ok)
      return InvalidArgumentError(fmt::format("{}: bad value for {}: \"{}\"", where, key, value));
  }
  // Samples must come from the runs the header names: train and test never share a run.
  for (Split split : {Split::kTrain, Split::kTest}) {
    const std::vector<int>& runs = split == Split::kTrain ? m.plan.train_runs : m.plan.test_runs;
    for (const Sample& s : m.samples(split)) {
      if (s.source.run != m.plan.reference_run ||
          std::find(runs.begin(), runs.end(), s.target.run) == runs.end()) {
        return InvalidArgumentError(
            fmt::format("{}: {} sample {} ({} -> {}) is not from reference run {} to a {} run ({})",
                        path, SplitName(split), s.id, ToString(s.source), ToString(s.target),
                        m.plan.reference_run, SplitName(split), RunList(runs)));
      }
    }
  }
  return m;
}

Status WriteManifest(const std::string& path, const Manifest& manifest) {
  return WriteFileAtomic(path, FormatManifest(manifest));
}

StatusOr<Manifest> ReadManifest(const std::string& path) {
  NOCTUA_ASSIGN_OR_RETURN(std::string text, ReadFileToString(path));
  return ParseManifest(text, path);
}

Status CheckManifestMatches(const Manifest& manifest, const UtiasDataset& dataset) {
  const std::string actual = DatasetFingerprint(dataset);
  if (actual != manifest.dataset_sha256) {
    return FailedPreconditionError(
        fmt::format("manifest was drawn from a dataset with fingerprint {} ({}), but {} has {}",
                    manifest.dataset_sha256, manifest.dataset_root, dataset.layout.root(), actual));
  }
  return Status::Ok();
}

}  // namespace noctua
