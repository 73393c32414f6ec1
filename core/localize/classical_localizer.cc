#include "core/localize/classical_localizer.h"

#include <fmt/format.h>

#include "core/localize/sparse_localizer.h"

namespace noctua {
namespace {

// SURF (Noctua's own), SIFT and ORB (OpenCV) with the ratio test.
class ClassicalSparseFeatures final : public SparseFeatures {
 public:
  ClassicalSparseFeatures(ClassicalMethod method, const ClassicalOptions& options)
      : method_(method), options_(options) {}
  std::string_view name() const override { return ClassicalMethodName(method_); }
  StatusOr<ClassicalFeatures> Extract(const cv::Mat& left) const override {
    return ExtractClassicalFeatures(left, method_, options_);
  }
  StatusOr<std::vector<FeatureMatch>> Match(const ClassicalFeatures& source,
                                            const ClassicalFeatures& target) const override {
    return MatchClassicalFeatures(source, target, options_);
  }

 private:
  ClassicalMethod method_;
  ClassicalOptions options_;
};

}  // namespace

StatusOr<std::unique_ptr<Localizer>> CreateClassicalLocalizer(ClassicalMethod method,
                                                              const ClassicalOptions& options,
                                                              double min_depth, double max_depth) {
  NOCTUA_RETURN_IF_ERROR(options.Validate().WithContext("features.classical"));
  return CreateSparseLocalizer(std::make_unique<ClassicalSparseFeatures>(method, options),
                               options.sgbm, min_depth, max_depth,
                               fmt::format("{}@builtin", ClassicalMethodName(method)));
}

}  // namespace noctua
