#include "core/models/method_registry.h"

#include <algorithm>

#include <fmt/format.h>

namespace noctua {
namespace {

constexpr LossSet kFeatureLosses{/*style=*/false, /*content=*/false, /*pose=*/true,
                                 /*keypoint=*/true, /*surf=*/false};
constexpr LossSet kPerceptualLosses{true, true, false, false, false};
constexpr LossSet kAllFourLosses{true, true, true, true, false};
constexpr LossSet kSurfLosses{true, true, false, false, true};

std::vector<MethodInfo> BuildTable() {
  using IT = ImageTransform;
  using FS = FeatureSource;
  const TrainingStage featnet_only{false, true, kFeatureLosses};
  const TrainingStage none{};
  std::vector<MethodInfo> t;
  t.push_back({Method::kTransNet, "transnet", "TransNet", IT::kTransNet, FS::kFeatNet, false,
               true, 1, {{true, false, kPerceptualLosses}, none}});
  t.push_back({Method::kFeatNet, "featnet", "FeatNet", IT::kNone, FS::kFeatNet, false, false, 1,
               {featnet_only, none}});
  // Stage 2 trains TransNet through the frozen stage-1 FeatNet on all four losses.
  t.push_back({Method::kTransNetAfterFeatNet, "transnet-after-featnet", "TransNet <- FeatNet",
               IT::kTransNet, FS::kFeatNet, false, false, 2,
               {featnet_only, {true, false, kAllFourLosses}}});
  t.push_back({Method::kJoint, "joint", "TransNet + FeatNet", IT::kTransNet, FS::kFeatNet, false,
               false, 1, {{true, true, kAllFourLosses}, none}});
  t.push_back({Method::kSurf, "surf", "SURF", IT::kNone, FS::kSurf, false, false, 0, {none, none}});
  t.push_back({Method::kTransNetSurf, "transnet-surf", "TransNet + SURF", IT::kTransNet,
               FS::kSurf, false, false, 1, {{true, false, kSurfLosses}, none}});
  t.push_back({Method::kSumLog, "sumlog", "SumLog", IT::kSumLog, FS::kFeatNet, true, true, 1,
               {{true, false, kFeatureLosses}, none}});
  t.push_back({Method::kSumLogE, "sumlog-e", "SumLog-E", IT::kSumLogE, FS::kFeatNet, true, true,
               1, {{true, false, kFeatureLosses}, none}});
  t.push_back({Method::kMlpE, "mlp-e", "MLP-E", IT::kMlpE, FS::kFeatNet, true, true, 1,
               {{true, false, kFeatureLosses}, none}});
  t.push_back({Method::kSift, "sift", "SIFT", IT::kNone, FS::kSift, false, false, 0, {none, none}});
  t.push_back({Method::kOrb, "orb", "ORB", IT::kNone, FS::kOrb, false, false, 0, {none, none}});
  t.push_back({Method::kXFeat, "xfeat", "XFeat (pretrained)", IT::kNone, FS::kXFeat, false, false,
               0, {none, none}});
  t.push_back({Method::kXFeatLighterGlue, "xfeat-lighterglue", "XFeat + LighterGlue (pretrained)",
               IT::kNone, FS::kXFeat, false, false, 0, {none, none}});
  t.push_back({Method::kDiskLightGlue, "disk-lightglue", "DISK + LightGlue (pretrained)",
               IT::kNone, FS::kDisk, false, false, 0, {none, none}});
  t.push_back({Method::kAlikedLightGlue, "aliked-lightglue", "ALIKED + LightGlue (pretrained)",
               IT::kNone, FS::kAliked, false, false, 0, {none, none}});
  return t;
}

}  // namespace

const std::vector<MethodInfo>& AllMethods() {
  static const std::vector<MethodInfo>* table = new std::vector<MethodInfo>(BuildTable());
  return *table;
}

const MethodInfo& GetMethodInfo(Method method) {
  for (const MethodInfo& m : AllMethods()) {
    if (m.method == method) return m;
  }
  return AllMethods().front();  // unreachable: every enumerator is in the table
}

std::string_view MethodName(Method method) { return GetMethodInfo(method).name; }

std::string MethodNamesForHelp() {
  std::string s;
  for (const MethodInfo& m : AllMethods()) s += (s.empty() ? "" : ", ") + std::string(m.name);
  return s;
}

StatusOr<Method> ParseMethod(std::string_view name) {
  for (const MethodInfo& m : AllMethods()) {
    if (m.name == name) return m.method;
  }
  return InvalidArgumentError(
      fmt::format("unknown method '{}' (expected one of: {})", name, MethodNamesForHelp()));
}

StatusOr<std::vector<Method>> ParseMethodList(std::string_view names) {
  std::vector<Method> out;
  if (names == "all") {
    for (const MethodInfo& m : AllMethods()) out.push_back(m.method);
    return out;
  }
  size_t start = 0;
  while (start <= names.size()) {
    size_t comma = names.find(',', start);
    if (comma == std::string_view::npos) comma = names.size();
    std::string_view item = names.substr(start, comma - start);
    while (!item.empty() && item.front() == ' ') item.remove_prefix(1);
    while (!item.empty() && item.back() == ' ') item.remove_suffix(1);
    if (item.empty()) {
      return InvalidArgumentError(fmt::format("method list '{}': empty name", names));
    }
    NOCTUA_ASSIGN_OR_RETURN(Method m, ParseMethod(item));
    if (std::find(out.begin(), out.end(), m) != out.end()) {
      return InvalidArgumentError(fmt::format("method list '{}': '{}' given twice", names, item));
    }
    out.push_back(m);
    start = comma + 1;
  }
  return out;
}

}  // namespace noctua
