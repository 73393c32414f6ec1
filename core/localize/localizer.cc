#include "core/localize/localizer.h"

#include <fmt/format.h>

namespace noctua {

StageTimings& StageTimings::operator+=(const StageTimings& o) {
  decode_ms += o.decode_ms;
  disparity_ms += o.disparity_ms;
  networks_ms += o.networks_ms;
  matching_ms += o.matching_ms;
  ransac_ms += o.ransac_ms;
  return *this;
}

Status ValidateStereoFrame(const StereoFrame& frame, int size_multiple, std::string_view field) {
  if (frame.left.empty()) return InvalidArgumentError(fmt::format("{}.left: empty image", field));
  if (frame.right.empty()) {
    return InvalidArgumentError(fmt::format("{}.right: empty image", field));
  }
  if (frame.left.width() != frame.right.width() || frame.left.height() != frame.right.height()) {
    return InvalidArgumentError(fmt::format("{}: left is {} x {} but right is {} x {}", field,
                                            frame.left.width(), frame.left.height(),
                                            frame.right.width(), frame.right.height()));
  }
  if (size_multiple > 1 &&
      (frame.left.width() % size_multiple != 0 || frame.left.height() % size_multiple != 0)) {
    return InvalidArgumentError(fmt::format("{}.left: {} x {} is not a multiple of {}", field,
                                            frame.left.width(), frame.left.height(),
                                            size_multiple));
  }
  Status s = frame.calibration.Validate();
  if (!s.ok()) return s.WithContext(field);
  return Status::Ok();
}

std::vector<StatusOr<LocalizationResult>> Localizer::MatchBatch(
    const std::vector<PairRef>& pairs, const RansacOptions& ransac) const {
  std::vector<StatusOr<LocalizationResult>> out;
  out.reserve(pairs.size());
  for (const PairRef& p : pairs) {
    if (p.source == nullptr || p.target == nullptr) {
      out.emplace_back(InvalidArgumentError("MatchBatch: a pair without its frames"));
    } else {
      out.push_back(Match(*p.source, *p.target, ransac));
    }
  }
  return out;
}

StatusOr<LocalizationResult> Localizer::Localize(const StereoFrame& source,
                                                 const StereoFrame& target,
                                                 const RansacOptions& ransac) const {
  NOCTUA_ASSIGN_OR_RETURN(std::shared_ptr<const PreparedFrame> s,
                          Prepare(source, FrameRole::kSource));
  NOCTUA_ASSIGN_OR_RETURN(std::shared_ptr<const PreparedFrame> t,
                          Prepare(target, FrameRole::kTarget));
  return Match(*s, *t, ransac);
}

}  // namespace noctua
