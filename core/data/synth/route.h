// The route of the rendered world: a road centre line of straights and corner arcs on flat
// ground (world frame: x east, y north, z up), sampled every 0.25 m, and a ground map that
// gives, for any ground point near the road, its arclength s along the centre line and its
// signed lateral distance d (positive to the left of the driving direction).
//
// The corners turn left and right so that the heading stays within a 90 degree band: every
// step advances along the band's bisector, so the road never crosses or comes back to
// itself.
// Thread-safety: immutable after Build; queries may run on any thread.
#ifndef NOCTUA_CORE_DATA_SYNTH_ROUTE_H_
#define NOCTUA_CORE_DATA_SYNTH_ROUTE_H_

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "core/data/synth/synth_options.h"

namespace noctua::synth {

struct RoutePoint {
  Eigen::Vector2d position;
  double heading = 0;  // radians, counter-clockwise from +x
  Eigen::Vector2d Tangent() const { return {std::cos(heading), std::sin(heading)}; }
  Eigen::Vector2d Left() const { return {-std::sin(heading), std::cos(heading)}; }
};

// What the ground map knows about a ground point.
struct RoadCoordinates {
  bool near = false;  // within map_radius of the centre line; s and d are meaningless otherwise
  double s = 0;       // arclength of the closest centre-line point (m)
  double d = 0;       // signed lateral distance, left positive (m)
};

class Route {
 public:
  static constexpr double kStep = 0.25;  // centre-line sampling (m)

  // A route of at least `length` metres from `seed`.
  static Route Build(const SynthRouteOptions& options, double length, uint64_t seed,
                     double map_radius = 40.0);

  double length() const { return kStep * static_cast<double>(points_.size() - 1); }
  double map_radius() const { return map_radius_; }
  // The centre line at arclength s (clamped to [0, length]), linearly interpolated.
  RoutePoint At(double s) const;
  // (s, d) of a ground point, bilinearly interpolated from the 0.5 m map.
  RoadCoordinates Locate(double x, double y) const;
  // Indices of corners: the arclengths where a corner arc starts and ends.
  const std::vector<std::pair<double, double>>& corners() const { return corners_; }

 private:
  static constexpr int kTileCells = 32;
  static constexpr double kCell = 0.5;
  struct Cell {
    float s = 0, d = 0;
    float dist = 1e30f;
  };
  void BuildMap();
  const Cell* CellAt(int64_t cx, int64_t cy) const;
  Cell* MutableCell(int64_t cx, int64_t cy);

  std::vector<RoutePoint> points_;
  std::vector<std::pair<double, double>> corners_;
  double map_radius_ = 40.0;
  // Sparse tiles over a bounding grid of tiles.
  Eigen::Vector2d origin_;  // world position of cell (0, 0)'s centre
  int64_t tiles_x_ = 0, tiles_y_ = 0;
  std::vector<int32_t> tile_index_;  // tiles_x_ * tiles_y_, -1 where no tile
  std::vector<Cell> tiles_;          // kTileCells^2 cells per allocated tile
};

}  // namespace noctua::synth

#endif  // NOCTUA_CORE_DATA_SYNTH_ROUTE_H_
