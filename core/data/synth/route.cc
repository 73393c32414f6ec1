#include "core/data/synth/route.h"

#include <algorithm>
#include <cmath>

#include "core/data/synth/random.h"

namespace noctua::synth {
namespace {
constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;
}  // namespace

Route Route::Build(const SynthRouteOptions& o, double length, uint64_t seed, double map_radius) {
  Route route;
  route.map_radius_ = map_radius;
  Rng rng(HashU64(seed, 0x726f757465ULL));
  const double band_lo = rng.Uniform(0, 2 * kPi);  // the heading band's lower edge
  double base = band_lo + (rng.Bernoulli(0.5) ? 0.0 : kPi / 2);
  std::vector<double> headings;  // one per step
  // Straight then corner, until long enough.
  const size_t needed = static_cast<size_t>(std::ceil(length / kStep)) + 1;
  while (headings.size() < needed) {
    // A straight with a gentle bend that is zero at both ends (no kinks at the corners).
    const double L = rng.Uniform(o.straight_min, o.straight_max);
    const int n = std::max(1, static_cast<int>(L / kStep));
    const double amp = o.bend_amplitude_deg * kDeg * rng.Uniform(-1, 1);
    const int lobes = rng.UniformInt(1, 2);
    for (int i = 0; i < n; ++i) {
      headings.push_back(base + amp * std::sin(kPi * lobes * (i + 0.5) / n));
    }
    // A corner: turn by one of a few angles, staying inside [band_lo, band_lo + 90 deg].
    const double angles[] = {90, 90, 90, 60, 45, 30};
    double turn = 0;
    for (int tries = 0; tries < 16; ++tries) {
      const double a = angles[rng.UniformInt(0, 5)] * kDeg * (rng.Bernoulli(0.5) ? 1 : -1);
      const double next = base + a;
      if (next >= band_lo - 1e-9 && next <= band_lo + kPi / 2 + 1e-9) {
        turn = a;
        break;
      }
    }
    if (turn == 0) turn = (base > band_lo + kPi / 4) ? -kPi / 2 : kPi / 2;
    const double R = rng.Uniform(o.turn_radius_min, o.turn_radius_max);
    const int m = std::max(2, static_cast<int>(std::abs(turn) * R / kStep));
    const double s0 = kStep * static_cast<double>(headings.size());
    for (int i = 0; i < m; ++i) headings.push_back(base + turn * (i + 0.5) / m);
    route.corners_.emplace_back(s0, kStep * static_cast<double>(headings.size()));
    base += turn;
  }
  headings.resize(needed - 1);
  // Integrate: point i+1 = point i + step along the step's heading.
  route.points_.resize(needed);
  route.points_[0].position = Eigen::Vector2d::Zero();
  route.points_[0].heading = headings[0];
  for (size_t i = 0; i + 1 < needed; ++i) {
    const double h = headings[i];
    route.points_[i + 1].position =
        route.points_[i].position + kStep * Eigen::Vector2d(std::cos(h), std::sin(h));
  }
  // Heading at a point: the mean of the steps on either side.
  for (size_t i = 0; i < needed; ++i) {
    const double before = headings[i == 0 ? 0 : i - 1];
    const double after = headings[std::min(i, headings.size() - 1)];
    route.points_[i].heading = 0.5 * (before + after);
  }
  route.BuildMap();
  return route;
}

RoutePoint Route::At(double s) const {
  const double t = std::clamp(s / kStep, 0.0, static_cast<double>(points_.size() - 1));
  const size_t i = std::min(static_cast<size_t>(t), points_.size() - 2);
  const double f = t - static_cast<double>(i);
  RoutePoint p;
  p.position = (1 - f) * points_[i].position + f * points_[i + 1].position;
  p.heading = (1 - f) * points_[i].heading + f * points_[i + 1].heading;
  return p;
}

const Route::Cell* Route::CellAt(int64_t cx, int64_t cy) const {
  if (cx < 0 || cy < 0) return nullptr;
  const int64_t tx = cx / kTileCells, ty = cy / kTileCells;
  if (tx >= tiles_x_ || ty >= tiles_y_) return nullptr;
  const int32_t t = tile_index_[static_cast<size_t>(ty * tiles_x_ + tx)];
  if (t < 0) return nullptr;
  const int64_t lx = cx - tx * kTileCells, ly = cy - ty * kTileCells;
  return &tiles_[static_cast<size_t>(t) * kTileCells * kTileCells +
                 static_cast<size_t>(ly * kTileCells + lx)];
}

Route::Cell* Route::MutableCell(int64_t cx, int64_t cy) {
  const int64_t tx = cx / kTileCells, ty = cy / kTileCells;
  int32_t& t = tile_index_[static_cast<size_t>(ty * tiles_x_ + tx)];
  if (t < 0) {
    t = static_cast<int32_t>(tiles_.size() / (kTileCells * kTileCells));
    tiles_.resize(tiles_.size() + kTileCells * kTileCells);
  }
  const int64_t lx = cx - tx * kTileCells, ly = cy - ty * kTileCells;
  return &tiles_[static_cast<size_t>(t) * kTileCells * kTileCells +
                 static_cast<size_t>(ly * kTileCells + lx)];
}

void Route::BuildMap() {
  Eigen::Vector2d lo = points_[0].position, hi = lo;
  for (const RoutePoint& p : points_) {
    lo = lo.cwiseMin(p.position);
    hi = hi.cwiseMax(p.position);
  }
  const double margin = map_radius_ + 2 * kCell;
  origin_ = lo - Eigen::Vector2d(margin, margin);
  const double tile_size = kTileCells * kCell;
  tiles_x_ = static_cast<int64_t>(std::ceil((hi.x() - lo.x() + 2 * margin) / tile_size)) + 1;
  tiles_y_ = static_cast<int64_t>(std::ceil((hi.y() - lo.y() + 2 * margin) / tile_size)) + 1;
  tile_index_.assign(static_cast<size_t>(tiles_x_ * tiles_y_), -1);
  // Rasterise each 0.5 m centre-line segment's neighbourhood, keeping the nearest segment.
  const double r = map_radius_ + kCell;
  for (size_t i = 0; i + 2 < points_.size() + 1; i += 2) {
    const size_t j = std::min(i + 2, points_.size() - 1);
    if (j == i) break;
    const Eigen::Vector2d a = points_[i].position, b = points_[j].position;
    const Eigen::Vector2d ab = b - a;
    const double len2 = ab.squaredNorm();
    const double sa = kStep * static_cast<double>(i), sb = kStep * static_cast<double>(j);
    const Eigen::Vector2d blo = a.cwiseMin(b) - Eigen::Vector2d(r, r) - origin_;
    const Eigen::Vector2d bhi = a.cwiseMax(b) + Eigen::Vector2d(r, r) - origin_;
    const int64_t x0 = std::max<int64_t>(0, static_cast<int64_t>(std::floor(blo.x() / kCell)));
    const int64_t y0 = std::max<int64_t>(0, static_cast<int64_t>(std::floor(blo.y() / kCell)));
    const int64_t x1 = std::min<int64_t>(tiles_x_ * kTileCells - 1,
                                         static_cast<int64_t>(std::ceil(bhi.x() / kCell)));
    const int64_t y1 = std::min<int64_t>(tiles_y_ * kTileCells - 1,
                                         static_cast<int64_t>(std::ceil(bhi.y() / kCell)));
    for (int64_t cy = y0; cy <= y1; ++cy) {
      for (int64_t cx = x0; cx <= x1; ++cx) {
        const Eigen::Vector2d p = origin_ + Eigen::Vector2d(cx * kCell, cy * kCell);
        const double t = std::clamp((p - a).dot(ab) / len2, 0.0, 1.0);
        const Eigen::Vector2d q = a + t * ab;
        const double dist = (p - q).norm();
        if (dist > r) continue;
        Cell* c = MutableCell(cx, cy);
        if (dist < c->dist) {
          c->dist = static_cast<float>(dist);
          c->s = static_cast<float>(sa + t * (sb - sa));
          const double cross = ab.x() * (p - q).y() - ab.y() * (p - q).x();
          c->d = static_cast<float>(cross >= 0 ? dist : -dist);
        }
      }
    }
  }
}

RoadCoordinates Route::Locate(double x, double y) const {
  RoadCoordinates out;
  const double gx = (x - origin_.x()) / kCell, gy = (y - origin_.y()) / kCell;
  if (!(gx >= 0) || !(gy >= 0)) return out;
  const int64_t cx = static_cast<int64_t>(gx), cy = static_cast<int64_t>(gy);
  const Cell* c00 = CellAt(cx, cy);
  const Cell* c10 = CellAt(cx + 1, cy);
  const Cell* c01 = CellAt(cx, cy + 1);
  const Cell* c11 = CellAt(cx + 1, cy + 1);
  if (!c00 || !c10 || !c01 || !c11) return out;
  if (c00->dist > 1e29f || c10->dist > 1e29f || c01->dist > 1e29f || c11->dist > 1e29f) {
    return out;
  }
  const double fx = gx - static_cast<double>(cx), fy = gy - static_cast<double>(cy);
  const double w00 = (1 - fx) * (1 - fy), w10 = fx * (1 - fy), w01 = (1 - fx) * fy, w11 = fx * fy;
  // Across the medial axis (inner side of corners, far from the road) the nearest points
  // jump; take the nearest cell there instead of blending unrelated values.
  const float smax = std::max({c00->s, c10->s, c01->s, c11->s});
  const float smin = std::min({c00->s, c10->s, c01->s, c11->s});
  if (smax - smin > 3.0f) {
    const Cell* best = c00;
    for (const Cell* c : {c10, c01, c11}) {
      if (c->dist < best->dist) best = c;
    }
    out.near = true;
    out.s = best->s;
    out.d = best->d;
    return out;
  }
  out.near = true;
  out.s = w00 * c00->s + w10 * c10->s + w01 * c01->s + w11 * c11->s;
  out.d = w00 * c00->d + w10 * c10->d + w01 * c01->d + w11 * c11->d;
  return out;
}

}  // namespace noctua::synth
