#include "core/features/surf_detector.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>

namespace noctua {
namespace {

constexpr float kNoResponse = std::numeric_limits<float>::quiet_NaN();

double ApplyBoxes(const IntegralImage& ii, const std::vector<SurfBox>& boxes, int x0, int y0) {
  double sum = 0.0;
  for (const SurfBox& b : boxes) {
    sum += b.weight * ii.BoxSumInside(x0 + b.x0, y0 + b.y0, x0 + b.x1, y0 + b.y1);
  }
  return sum;
}

// det(H) and the trace sign of one layer on its octave's grid; NaN where the filter does not
// fit inside the image.
struct Layer {
  int size = 0;
  std::vector<float> det;
  std::vector<int8_t> sign;
};

Layer ComputeLayer(const IntegralImage& ii, const HessianFilter& filter, int step, int cols,
                   int rows) {
  Layer layer;
  layer.size = filter.size;
  layer.det.assign(static_cast<size_t>(cols) * rows, kNoResponse);
  layer.sign.assign(static_cast<size_t>(cols) * rows, 0);
  const int L = filter.size;
  // Top-left of the filter centred on cell (c, r): c m + m / 2 - L / 2 (L is odd when m = 1 and
  // even otherwise, so the centre (c m + (m - 1) / 2) is the filter's centre exactly).
  const int offset = step / 2 - L / 2;
  for (int r = 0; r < rows; ++r) {
    const int y0 = r * step + offset;
    if (y0 < 0 || y0 + L > ii.height()) continue;
    for (int c = 0; c < cols; ++c) {
      const int x0 = c * step + offset;
      if (x0 < 0 || x0 + L > ii.width()) continue;
      const HessianResponse h = ComputeHessianResponse(ii, filter, x0, y0);
      const size_t k = static_cast<size_t>(r) * cols + c;
      layer.det[k] = static_cast<float>(h.det);
      layer.sign[k] = h.trace > 0 ? 1 : -1;
    }
  }
  return layer;
}

}  // namespace

HessianResponse ComputeHessianResponse(const IntegralImage& integral, const HessianFilter& filter,
                                       int x0, int y0) {
  HessianResponse h;
  h.dxx = ApplyBoxes(integral, filter.dxx, x0, y0);
  h.dyy = ApplyBoxes(integral, filter.dyy, x0, y0);
  h.dxy = ApplyBoxes(integral, filter.dxy, x0, y0);
  h.det = SurfHessianDeterminant(h.dxx, h.dyy, h.dxy);
  h.trace = h.dxx + h.dyy;
  return h;
}

StatusOr<std::vector<SurfKeypoint>> DetectSurfKeypoints(const IntegralImage& integral,
                                                        const SurfOptions& options) {
  NOCTUA_RETURN_IF_ERROR(options.Validate());
  std::vector<SurfKeypoint> keypoints;
  const int n_layers = options.octave_layers + 2;
  for (int octave = 0; octave < options.octaves; ++octave) {
    const int step = 1 << octave;
    const int cols = integral.width() / step;
    const int rows = integral.height() / step;
    if (cols < 3 || rows < 3) break;
    std::vector<Layer> layers;
    layers.reserve(static_cast<size_t>(n_layers));
    for (int l = 0; l < n_layers; ++l) {
      const int size = (9 + 6 * l) * step;
      if (size > integral.width() || size > integral.height()) break;
      StatusOr<HessianFilter> filter = MakeHessianFilter(size);
      if (!filter.ok()) return filter.status();
      layers.push_back(ComputeLayer(integral, *filter, step, cols, rows));
    }
    if (layers.size() < 3) break;  // nothing searchable here or in larger octaves
    const auto at = [cols](const Layer& layer, int c, int r) {
      return layer.det[static_cast<size_t>(r) * cols + c];
    };
    for (int l = 1; l + 1 < static_cast<int>(layers.size()) && l <= options.octave_layers; ++l) {
      const Layer& below = layers[static_cast<size_t>(l - 1)];
      const Layer& mid = layers[static_cast<size_t>(l)];
      const Layer& above = layers[static_cast<size_t>(l + 1)];
      for (int r = 1; r + 1 < rows; ++r) {
        for (int c = 1; c + 1 < cols; ++c) {
          const float v = at(mid, c, r);
          if (!(v > options.hessian_threshold)) continue;  // also skips NaN
          // The largest filter decides whether the whole neighbourhood exists.
          bool ok = true;
          for (int dr = -1; dr <= 1 && ok; ++dr) {
            for (int dc = -1; dc <= 1 && ok; ++dc) ok = !std::isnan(at(above, c + dc, r + dr));
          }
          if (!ok) continue;
          // 3 x 3 x 3 maximum. A tie (exactly symmetric responses, as of a blob centred between
          // two pixels) goes to the point last in (layer, row, column) order, so that a plateau
          // keeps one point instead of none.
          bool is_max = true;
          const Layer* stack[3] = {&below, &mid, &above};
          for (int dl = -1; dl <= 1 && is_max; ++dl) {
            for (int dr = -1; dr <= 1 && is_max; ++dr) {
              for (int dc = -1; dc <= 1 && is_max; ++dc) {
                if (dl == 0 && dr == 0 && dc == 0) continue;
                const float n = at(*stack[dl + 1], c + dc, r + dr);
                const bool later = dl > 0 || (dl == 0 && (dr > 0 || (dr == 0 && dc > 0)));
                if (n > v || (n == v && later)) is_max = false;
              }
            }
          }
          if (!is_max) continue;
          // Quadratic fit in (c, r, layer) grid units: offset = -H^-1 g.
          const auto V = [&](int dc, int dr, int dl) -> double {
            const Layer& layer = dl < 0 ? below : (dl > 0 ? above : mid);
            return at(layer, c + dc, r + dr);
          };
          Eigen::Vector3d g(0.5 * (V(1, 0, 0) - V(-1, 0, 0)), 0.5 * (V(0, 1, 0) - V(0, -1, 0)),
                            0.5 * (V(0, 0, 1) - V(0, 0, -1)));
          Eigen::Matrix3d H;
          H(0, 0) = V(1, 0, 0) - 2 * v + V(-1, 0, 0);
          H(1, 1) = V(0, 1, 0) - 2 * v + V(0, -1, 0);
          H(2, 2) = V(0, 0, 1) - 2 * v + V(0, 0, -1);
          H(0, 1) = H(1, 0) = 0.25 * (V(1, 1, 0) - V(-1, 1, 0) - V(1, -1, 0) + V(-1, -1, 0));
          H(0, 2) = H(2, 0) = 0.25 * (V(1, 0, 1) - V(-1, 0, 1) - V(1, 0, -1) + V(-1, 0, -1));
          H(1, 2) = H(2, 1) = 0.25 * (V(0, 1, 1) - V(0, -1, 1) - V(0, 1, -1) + V(0, -1, -1));
          const Eigen::FullPivLU<Eigen::Matrix3d> lu(H);
          if (!lu.isInvertible()) continue;
          const Eigen::Vector3d off = -lu.solve(g);
          if (!off.allFinite() || off.cwiseAbs().maxCoeff() > 1.0) continue;

          SurfKeypoint kp;
          kp.x = c * step + 0.5 * (step - 1) + off.x() * step;
          kp.y = r * step + 0.5 * (step - 1) + off.y() * step;
          kp.size = mid.size + off.z() * 6 * step;
          kp.scale = SurfScaleFromSize(kp.size);
          kp.response = v + 0.5 * g.dot(off);
          kp.laplacian = mid.sign[static_cast<size_t>(r) * cols + c];
          kp.octave = octave;
          kp.layer = l;
          keypoints.push_back(kp);
        }
      }
    }
  }
  std::sort(keypoints.begin(), keypoints.end(), [](const SurfKeypoint& a, const SurfKeypoint& b) {
    if (a.response != b.response) return a.response > b.response;
    if (a.y != b.y) return a.y < b.y;
    return a.x < b.x;
  });
  if (options.max_keypoints > 0 && static_cast<int>(keypoints.size()) > options.max_keypoints) {
    keypoints.resize(static_cast<size_t>(options.max_keypoints));
  }
  return keypoints;
}

}  // namespace noctua
