#include "core/data/disparity.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <filesystem>
#include <vector>

#include "core/data/image_codec.h"
#include "core/data/sgbm.h"
#include "core/data/sha256.h"
#include "core/util/files.h"

namespace noctua {

StatusOr<FloatImage> ComputeDisparity(const Image& left, const Image& right, const SgbmOptions& o) {
  NOCTUA_RETURN_IF_ERROR(o.Validate());
  if (left.empty() || left.width() != right.width() || left.height() != right.height()) {
    return InvalidArgumentError(fmt::format("stereo pair sizes differ: {} x {} and {} x {}",
                                            left.width(), left.height(), right.width(),
                                            right.height()));
  }
  const Image gl = ToGrey(left), gr = ToGrey(right);
  FloatImage out(left.width(), left.height());
  std::vector<int16_t> fixed(out.size());
  NOCTUA_RETURN_IF_ERROR(RunSgbm(gl.data(), gr.data(), gl.width(), gl.height(),
                                 SgbmParametersOf(o), fixed.data()));
  const float min_value = static_cast<float>(o.min_value);
  for (size_t i = 0; i < fixed.size(); ++i) {
    out.data()[i] = std::max(fixed[i] / 16.0f, min_value);
  }
  return out;
}

StatusOr<DisparityCache> DisparityCache::Open(const std::string& directory,
                                              const SgbmOptions& options) {
  NOCTUA_RETURN_IF_ERROR(options.Validate());
  if (!directory.empty()) NOCTUA_RETURN_IF_ERROR(MakeDirectories(directory));
  return DisparityCache(directory, options);
}

std::string DisparityCache::Key(const Image& left, const Image& right) const {
  Sha256 h;
  h.Update(options_.Key());
  for (const Image* im : {&left, &right}) {
    h.Update(fmt::format("|{}x{}x{}|", im->width(), im->height(), im->channels()));
    h.Update(im->data(), im->size_bytes());
  }
  return h.FinishHex();
}

std::string DisparityCache::PathForKey(const std::string& key) const {
  return fmt::format("{}/{}/{}.pfm", directory_, key.substr(0, 2), key);
}

StatusOr<FloatImage> DisparityCache::Get(const Image& left, const Image& right, bool* hit) const {
  if (hit != nullptr) *hit = false;
  if (directory_.empty()) return ComputeDisparity(left, right, options_);
  const std::string path = PathForKey(Key(left, right));
  if (PathExists(path)) {
    StatusOr<FloatImage> cached = ReadFloatImageFile(path);
    if (cached.ok() && cached->width() == left.width() && cached->height() == left.height()) {
      if (hit != nullptr) *hit = true;
      return cached;
    }
    spdlog::warn("disparity cache: recomputing damaged entry {}: {}", path,
                 cached.ok() ? "wrong size" : cached.status().ToString());
  }
  NOCTUA_ASSIGN_OR_RETURN(FloatImage disparity, ComputeDisparity(left, right, options_));
  NOCTUA_RETURN_IF_ERROR(MakeDirectories(std::filesystem::path(path).parent_path().string()));
  NOCTUA_RETURN_IF_ERROR(WriteFloatImageFile(path, disparity));
  return disparity;
}

void DisparityErrorStats::Add(const DisparityErrorStats& o) {
  pixels += o.pixels;
  truth_pixels += o.truth_pixels;
  valid_pixels += o.valid_pixels;
  sum_abs += o.sum_abs;
  sum_signed += o.sum_signed;
  sum_sq += o.sum_sq;
  over_1px += o.over_1px;
  over_3px += o.over_3px;
  abs_errors.insert(abs_errors.end(), o.abs_errors.begin(), o.abs_errors.end());
}

double DisparityErrorStats::median_abs() const {
  if (abs_errors.empty()) return 0;
  std::vector<float> e = abs_errors;
  std::nth_element(e.begin(), e.begin() + e.size() / 2, e.end());
  return e[e.size() / 2];
}

StatusOr<DisparityErrorStats> CompareDisparity(const FloatImage& disparity, const FloatImage& depth,
                                               double fu, double baseline, const SgbmOptions& o,
                                               double min_depth, double max_depth,
                                               bool collect_errors) {
  if (disparity.width() != depth.width() || disparity.height() != depth.height()) {
    return InvalidArgumentError(fmt::format("disparity is {} x {} but depth is {} x {}",
                                            disparity.width(), disparity.height(), depth.width(),
                                            depth.height()));
  }
  DisparityErrorStats s;
  const double lo = o.min_disparity, hi = o.min_disparity + o.num_disparities - 1;
  for (int y = 0; y < depth.height(); ++y) {
    for (int x = 0; x < depth.width(); ++x) {
      ++s.pixels;
      const double z = depth.at(x, y);
      if (!std::isfinite(z) || z < min_depth || z > max_depth) continue;
      const double truth = fu * baseline / z;
      if (truth < lo || truth > hi) continue;
      ++s.truth_pixels;
      const double d = disparity.at(x, y);
      if (!(d > o.min_value * 1.5)) continue;  // clamped: SGBM found nothing
      ++s.valid_pixels;
      const double e = std::fabs(d - truth);
      s.sum_signed += d - truth;
      s.sum_abs += e;
      s.sum_sq += e * e;
      s.over_1px += e > 1;
      s.over_3px += e > 3;
      if (collect_errors) s.abs_errors.push_back(static_cast<float>(e));
    }
  }
  return s;
}

}  // namespace noctua
