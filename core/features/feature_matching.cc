#include "core/features/feature_matching.h"

#include <fmt/format.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>

namespace noctua {
namespace {

Status CheckShapes(const cv::Mat& query, const cv::Mat& train, int type, const char* what) {
  if (!query.empty() && query.type() != type) {
    return InvalidArgumentError(fmt::format("matching: query descriptors must be {}", what));
  }
  if (!train.empty() && train.type() != type) {
    return InvalidArgumentError(fmt::format("matching: train descriptors must be {}", what));
  }
  if (!query.empty() && !train.empty() && query.cols != train.cols) {
    return InvalidArgumentError(
        fmt::format("matching: descriptor widths differ ({} vs {})", query.cols, train.cols));
  }
  return Status::Ok();
}

// Keeps the best and second-best candidate of one query.
struct Best2 {
  double d1 = std::numeric_limits<double>::infinity();
  double d2 = std::numeric_limits<double>::infinity();
  int index = -1;
  void Offer(double d, int j) {
    if (d < d1) {
      d2 = d1;
      d1 = d;
      index = j;
    } else if (d < d2) {
      d2 = d;
    }
  }
};

}  // namespace

StatusOr<std::vector<FeatureMatch>> RatioTestMatch(const cv::Mat& query, const cv::Mat& train,
                                                   double ratio,
                                                   const std::vector<int>& query_classes,
                                                   const std::vector<int>& train_classes) {
  NOCTUA_RETURN_IF_ERROR(CheckShapes(query, train, CV_32FC1, "CV_32FC1"));
  const bool use_classes = !query_classes.empty() || !train_classes.empty();
  if (use_classes && (query_classes.size() != static_cast<size_t>(query.rows) ||
                      train_classes.size() != static_cast<size_t>(train.rows))) {
    return InvalidArgumentError("matching: class vectors must have one entry per descriptor");
  }
  if (!(ratio > 0 && ratio <= 1)) return InvalidArgumentError("matching: ratio must be in (0, 1]");
  std::vector<FeatureMatch> matches;
  if (query.empty() || train.empty()) return matches;
  const int dim = query.cols;
  for (int i = 0; i < query.rows; ++i) {
    const float* q = query.ptr<float>(i);
    Best2 best;
    for (int j = 0; j < train.rows; ++j) {
      if (use_classes &&
          query_classes[static_cast<size_t>(i)] != train_classes[static_cast<size_t>(j)]) {
        continue;
      }
      const float* t = train.ptr<float>(j);
      double d = 0;
      for (int k = 0; k < dim; ++k) {
        const double e = static_cast<double>(q[k]) - t[k];
        d += e * e;
      }
      best.Offer(d, j);  // squared distances: the order is the same
    }
    if (best.index < 0 || !std::isfinite(best.d2)) continue;
    const double d1 = std::sqrt(best.d1);
    if (d1 < ratio * std::sqrt(best.d2)) matches.push_back({i, best.index, d1});
  }
  return matches;
}

StatusOr<std::vector<FeatureMatch>> RatioTestMatchHamming(const cv::Mat& query,
                                                          const cv::Mat& train, double ratio) {
  NOCTUA_RETURN_IF_ERROR(CheckShapes(query, train, CV_8UC1, "CV_8UC1"));
  if (!(ratio > 0 && ratio <= 1)) return InvalidArgumentError("matching: ratio must be in (0, 1]");
  std::vector<FeatureMatch> matches;
  if (query.empty() || train.empty()) return matches;
  const int bytes = query.cols;
  for (int i = 0; i < query.rows; ++i) {
    const uint8_t* q = query.ptr<uint8_t>(i);
    Best2 best;
    for (int j = 0; j < train.rows; ++j) {
      const uint8_t* t = train.ptr<uint8_t>(j);
      int bits = 0;
      int k = 0;
      for (; k + 8 <= bytes; k += 8) {
        uint64_t a, b;
        std::memcpy(&a, q + k, 8);
        std::memcpy(&b, t + k, 8);
        bits += __builtin_popcountll(a ^ b);
      }
      for (; k < bytes; ++k) bits += __builtin_popcount(static_cast<unsigned>(q[k] ^ t[k]));
      best.Offer(bits, j);
    }
    if (best.index < 0 || !std::isfinite(best.d2)) continue;
    if (best.d1 < ratio * best.d2) matches.push_back({i, best.index, best.d1});
  }
  return matches;
}

}  // namespace noctua
