#include "core/localize/lightglue_matching.h"

#include <cstdint>
#include <utility>

#include <ATen/ATen.h>
#include <fmt/format.h>

#include "core/data/sha256.h"
#include "core/models/tensor_checks.h"
#include "core/util/files.h"

namespace noctua {
namespace {

LightGlueFeatures ToLightGlue(const ClassicalFeatures& f, int64_t dim) {
  LightGlueFeatures g;
  const int64_t n = static_cast<int64_t>(f.size());
  g.points = at::empty({n, 2}, at::kFloat);
  float* p = g.points.data_ptr<float>();
  for (int64_t i = 0; i < n; ++i) {
    p[2 * i] = static_cast<float>(f.points[static_cast<size_t>(i)].x());
    p[2 * i + 1] = static_cast<float>(f.points[static_cast<size_t>(i)].y());
  }
  g.descriptors = at::from_blob(const_cast<uint8_t*>(f.descriptors.data), {n, dim}, at::kFloat);
  g.width = f.image_width;
  g.height = f.image_height;
  return g;
}

}  // namespace

StatusOr<std::vector<FeatureMatch>> MatchWithLightGlue(const LightGlue& net,
                                                       const LightGlueParams& params,
                                                       const ClassicalFeatures& source,
                                                       const ClassicalFeatures& target,
                                                       std::string_view what) {
  const int dim = net.architecture().input_dim;
  for (const ClassicalFeatures* f : {&source, &target}) {
    if (f->descriptors.type() != CV_32F || f->descriptors.cols != dim ||
        !f->descriptors.isContinuous() || f->descriptors.rows != static_cast<int>(f->size())) {
      return InvalidArgumentError(fmt::format(
          "{}: descriptors must be continuous CV_32F rows of {}, one per keypoint", what, dim));
    }
  }
  return CatchTorchErrors(what, [&]() -> StatusOr<std::vector<FeatureMatch>> {
    NOCTUA_ASSIGN_OR_RETURN(const LightGlueMatches m,
                            net.Match(ToLightGlue(source, dim), ToLightGlue(target, dim), params));
    std::vector<FeatureMatch> out;
    out.reserve(m.pairs.size());
    for (size_t k = 0; k < m.pairs.size(); ++k) {
      out.push_back({m.pairs[k].first, m.pairs[k].second, 1.0 - m.scores[k]});
    }
    return out;
  });
}

StatusOr<RowLightGlue> LoadRowLightGlue(std::string_view row, std::string_view network,
                                        int64_t descriptor_dim, const std::string& net_path,
                                        const std::string& glue_path, c10::Device device) {
  NOCTUA_ASSIGN_OR_RETURN(LightGlue glue, LightGlue::Load(glue_path, device));
  if (glue.architecture().input_dim != descriptor_dim) {
    return InvalidArgumentError(fmt::format("{}: LightGlue for {}-d descriptors; {}'s are {}-d",
                                            glue_path, glue.architecture().input_dim, network,
                                            descriptor_dim));
  }
  NOCTUA_ASSIGN_OR_RETURN(const std::string net_bytes, ReadFileToString(net_path));
  NOCTUA_ASSIGN_OR_RETURN(const std::string glue_bytes, ReadFileToString(glue_path));
  std::string version = fmt::format("{}@{}+{}", row, Sha256Hex(net_bytes).substr(0, 12),
                                    Sha256Hex(glue_bytes).substr(0, 12));
  return RowLightGlue{std::move(glue), std::move(version)};
}

}  // namespace noctua
