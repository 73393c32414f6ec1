#include "core/geometry/path_errors.h"

#include <algorithm>
#include <cmath>

namespace noctua {
namespace {

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  const size_t mid = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid), v.end());
  const double hi = v[mid];
  if (v.size() % 2 == 1) return hi;
  return 0.5 * (hi + *std::max_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid)));
}

}  // namespace

PathError ComputePathError(const VehicleRelativePose& estimate,
                           const VehicleRelativePose& truth) {
  const Vector6d xi = (estimate.se3().Inverse() * truth.se3()).Log();
  PathError e;
  e.dx = xi(0);
  e.dy = xi(1);
  e.dtheta_deg = xi(5) * 180.0 / M_PI;
  return e;
}

bool SuccessCriterion::IsSuccess(const PathError& e) const {
  return std::hypot(e.dx, e.dy) <= max_translation && std::abs(e.dtheta_deg) <= max_yaw_deg;
}

void PathErrorAccumulator::AddLocalized(const PathError& e, int64_t inliers) {
  ++localized_;
  if (criterion_.IsSuccess(e)) ++successes_;
  sq_dx_ += e.dx * e.dx;
  sq_dy_ += e.dy * e.dy;
  sq_dth_ += e.dtheta_deg * e.dtheta_deg;
  abs_dx_ += std::abs(e.dx);
  abs_dy_ += std::abs(e.dy);
  abs_dth_ += std::abs(e.dtheta_deg);
  abs_dx_list_.push_back(std::abs(e.dx));
  abs_dy_list_.push_back(std::abs(e.dy));
  abs_dth_list_.push_back(std::abs(e.dtheta_deg));
  inliers_ += static_cast<double>(inliers);
}

void PathErrorAccumulator::AddFailure(int64_t inliers) {
  ++failed_;
  inliers_ += static_cast<double>(inliers);
}

void PathErrorAccumulator::Merge(const PathErrorAccumulator& o) {
  localized_ += o.localized_;
  failed_ += o.failed_;
  successes_ += o.successes_;
  sq_dx_ += o.sq_dx_;
  sq_dy_ += o.sq_dy_;
  sq_dth_ += o.sq_dth_;
  abs_dx_ += o.abs_dx_;
  abs_dy_ += o.abs_dy_;
  abs_dth_ += o.abs_dth_;
  abs_dx_list_.insert(abs_dx_list_.end(), o.abs_dx_list_.begin(), o.abs_dx_list_.end());
  abs_dy_list_.insert(abs_dy_list_.end(), o.abs_dy_list_.begin(), o.abs_dy_list_.end());
  abs_dth_list_.insert(abs_dth_list_.end(), o.abs_dth_list_.begin(), o.abs_dth_list_.end());
  inliers_ += o.inliers_;
}

PathErrorSummary PathErrorAccumulator::Summary() const {
  PathErrorSummary s;
  s.localized = localized_;
  s.failed = failed_;
  s.pairs = localized_ + failed_;
  if (localized_ > 0) {
    const double n = static_cast<double>(localized_);
    s.rms_dx = std::sqrt(sq_dx_ / n);
    s.rms_dy = std::sqrt(sq_dy_ / n);
    s.rms_dtheta_deg = std::sqrt(sq_dth_ / n);
    s.mean_abs_dx = abs_dx_ / n;
    s.mean_abs_dy = abs_dy_ / n;
    s.mean_abs_dtheta_deg = abs_dth_ / n;
    s.median_abs_dx = Median(abs_dx_list_);
    s.median_abs_dy = Median(abs_dy_list_);
    s.median_abs_dtheta_deg = Median(abs_dth_list_);
  }
  if (s.pairs > 0) {
    s.mean_inliers = inliers_ / static_cast<double>(s.pairs);
    s.success_rate = static_cast<double>(successes_) / static_cast<double>(s.pairs);
  }
  return s;
}

}  // namespace noctua
