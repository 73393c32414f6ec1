#include "core/data/synth/scene.h"

#include <algorithm>
#include <cmath>

namespace noctua::synth {
namespace {
constexpr double kPi = 3.14159265358979323846;
}  // namespace

Aabb Primitive::Bounds() const {
  Aabb b;
  switch (type) {
    case PrimitiveType::kBox: {
      const double c = std::abs(std::cos(yaw)), s = std::abs(std::sin(yaw));
      const Eigen::Vector3d e(c * half.x() + s * half.y(), s * half.x() + c * half.y(), half.z());
      b.lo = centre - e;
      b.hi = centre + e;
      break;
    }
    case PrimitiveType::kCylinder: {
      const Eigen::Vector3d e(half.x(), half.x(), half.z());
      b.lo = centre - e;
      b.hi = centre + e;
      break;
    }
    case PrimitiveType::kEllipsoid:
      b.lo = centre - half;
      b.hi = centre + half;
      break;
  }
  return b;
}

int Scene::AddMaterial(const Material& m) {
  materials_.push_back(m);
  return static_cast<int>(materials_.size()) - 1;
}

int Scene::Add(Primitive p) {
  p.cos_yaw = std::cos(p.yaw);
  p.sin_yaw = std::sin(p.yaw);
  p.id = static_cast<uint32_t>(primitives_.size());
  primitives_.push_back(p);
  return static_cast<int>(p.id);
}

void Scene::AddLamp(const Eigen::Vector3d& position) {
  lamps_.push_back(StreetLamp{position, static_cast<uint32_t>(lamps_.size())});
}

void Scene::Finalize(double lamp_range) {
  std::vector<Aabb> boxes;
  boxes.reserve(primitives_.size());
  for (const Primitive& p : primitives_) boxes.push_back(p.Bounds());
  bvh_.Build(boxes);

  lamp_range_ = lamp_range;
  cell_start_.clear();
  cell_lamps_.clear();
  if (lamps_.empty()) {
    grid_w_ = grid_h_ = 0;
    return;
  }
  Eigen::Vector2d lo = lamps_[0].position.head<2>(), hi = lo;
  for (const StreetLamp& l : lamps_) {
    lo = lo.cwiseMin(l.position.head<2>());
    hi = hi.cwiseMax(l.position.head<2>());
  }
  grid_origin_ = lo - Eigen::Vector2d::Constant(lamp_range);
  grid_w_ = static_cast<int64_t>(std::ceil((hi.x() - lo.x() + 2 * lamp_range) / kLampCell)) + 1;
  grid_h_ = static_cast<int64_t>(std::ceil((hi.y() - lo.y() + 2 * lamp_range) / kLampCell)) + 1;
  std::vector<std::vector<int32_t>> cells(static_cast<size_t>(grid_w_ * grid_h_));
  const int64_t reach = static_cast<int64_t>(std::ceil(lamp_range / kLampCell)) + 1;
  for (const StreetLamp& l : lamps_) {
    const Eigen::Vector2d g = (l.position.head<2>() - grid_origin_) / kLampCell;
    const int64_t gx = static_cast<int64_t>(g.x()), gy = static_cast<int64_t>(g.y());
    for (int64_t y = std::max<int64_t>(0, gy - reach); y <= std::min(grid_h_ - 1, gy + reach);
         ++y) {
      for (int64_t x = std::max<int64_t>(0, gx - reach); x <= std::min(grid_w_ - 1, gx + reach);
           ++x) {
        // Distance from the lamp to the cell's rectangle.
        const double cx0 = grid_origin_.x() + x * kLampCell, cy0 = grid_origin_.y() + y * kLampCell;
        const double dx = std::max({cx0 - l.position.x(), 0.0, l.position.x() - cx0 - kLampCell});
        const double dy = std::max({cy0 - l.position.y(), 0.0, l.position.y() - cy0 - kLampCell});
        if (dx * dx + dy * dy <= lamp_range * lamp_range) {
          cells[static_cast<size_t>(y * grid_w_ + x)].push_back(static_cast<int32_t>(l.id));
        }
      }
    }
  }
  cell_start_.reserve(cells.size() + 1);
  for (const auto& c : cells) {
    cell_start_.push_back(static_cast<int32_t>(cell_lamps_.size()));
    cell_lamps_.insert(cell_lamps_.end(), c.begin(), c.end());
  }
  cell_start_.push_back(static_cast<int32_t>(cell_lamps_.size()));
}

void Scene::LampsNear(double x, double y, std::vector<int>* out) const {
  out->clear();
  if (grid_w_ == 0) return;
  const double gx = (x - grid_origin_.x()) / kLampCell, gy = (y - grid_origin_.y()) / kLampCell;
  if (!(gx >= 0) || !(gy >= 0) || gx >= static_cast<double>(grid_w_) ||
      gy >= static_cast<double>(grid_h_)) {
    return;
  }
  const size_t c =
      static_cast<size_t>(static_cast<int64_t>(gy) * grid_w_ + static_cast<int64_t>(gx));
  for (int32_t i = cell_start_[c]; i < cell_start_[c + 1]; ++i) {
    out->push_back(cell_lamps_[static_cast<size_t>(i)]);
  }
}

bool Scene::IntersectPrimitive(const Primitive& p, const Ray& ray, double t_min, double t_max,
                               Hit* hit) const {
  const Eigen::Vector3d o = ray.origin - p.centre;
  const Eigen::Vector3d& d = ray.dir;
  switch (p.type) {
    case PrimitiveType::kBox: {
      // Into the box frame: rotate by -yaw about z.
      const Eigen::Vector3d ol(p.cos_yaw * o.x() + p.sin_yaw * o.y(),
                               -p.sin_yaw * o.x() + p.cos_yaw * o.y(), o.z());
      const Eigen::Vector3d dl(p.cos_yaw * d.x() + p.sin_yaw * d.y(),
                               -p.sin_yaw * d.x() + p.cos_yaw * d.y(), d.z());
      double t_near = -INFINITY, t_far = INFINITY;
      int axis_near = 0, axis_far = 0;
      for (int a = 0; a < 3; ++a) {
        if (dl[a] == 0.0) {
          if (std::abs(ol[a]) > p.half[a]) return false;
          continue;
        }
        const double inv = 1.0 / dl[a];
        double t0 = (-p.half[a] - ol[a]) * inv, t1 = (p.half[a] - ol[a]) * inv;
        if (t0 > t1) std::swap(t0, t1);
        if (t0 > t_near) {
          t_near = t0;
          axis_near = a;
        }
        if (t1 < t_far) {
          t_far = t1;
          axis_far = a;
        }
        if (t_near > t_far) return false;
      }
      double t;
      int axis;
      if (t_near > t_min) {
        t = t_near;
        axis = axis_near;
      } else {
        t = t_far;
        axis = axis_far;
      }
      if (!(t > t_min && t < t_max)) return false;
      if (!hit) return true;
      const Eigen::Vector3d pl = ol + t * dl;
      const double sign = pl[axis] > 0 ? 1.0 : -1.0;
      Eigen::Vector3d nl = Eigen::Vector3d::Zero();
      nl[axis] = sign;
      hit->t = t;
      hit->point = ray.origin + t * d;
      hit->normal = Eigen::Vector3d(p.cos_yaw * nl.x() - p.sin_yaw * nl.y(),
                                    p.sin_yaw * nl.x() + p.cos_yaw * nl.y(), nl.z());
      if (hit->normal.dot(d) > 0) hit->normal = -hit->normal;
      hit->face = axis * 2 + (sign > 0 ? 0 : 1);
      if (axis == 0) {
        hit->face_u = sign > 0 ? pl.y() + p.half.y() : p.half.y() - pl.y();
        hit->face_v = pl.z() + p.half.z();
      } else if (axis == 1) {
        hit->face_u = sign > 0 ? p.half.x() - pl.x() : pl.x() + p.half.x();
        hit->face_v = pl.z() + p.half.z();
      } else {
        hit->face_u = pl.x() + p.half.x();
        hit->face_v = pl.y() + p.half.y();
      }
      hit->material = axis == 2 ? p.top_material : p.material;
      return true;
    }
    case PrimitiveType::kCylinder: {
      const double r = p.half.x(), hz = p.half.z();
      double best = t_max;
      int face = -1;
      const double a = d.x() * d.x() + d.y() * d.y();
      if (a > 1e-18) {
        const double b = o.x() * d.x() + o.y() * d.y();
        const double c = o.x() * o.x() + o.y() * o.y() - r * r;
        const double disc = b * b - a * c;
        if (disc >= 0) {
          const double sq = std::sqrt(disc);
          for (const double t : {(-b - sq) / a, (-b + sq) / a}) {
            if (t > t_min && t < best && std::abs(o.z() + t * d.z()) <= hz) {
              best = t;
              face = 6;
              break;
            }
          }
        }
      }
      if (d.z() != 0) {
        for (const double zc : {-hz, hz}) {
          const double t = (zc - o.z()) / d.z();
          if (t > t_min && t < best) {
            const double x = o.x() + t * d.x(), y = o.y() + t * d.y();
            if (x * x + y * y <= r * r) {
              best = t;
              face = 7;
            }
          }
        }
      }
      if (face < 0) return false;
      if (!hit) return true;
      const Eigen::Vector3d pl = o + best * d;
      hit->t = best;
      hit->point = ray.origin + best * d;
      hit->face = face;
      if (face == 6) {
        hit->normal = Eigen::Vector3d(pl.x(), pl.y(), 0).normalized();
        hit->face_u = (std::atan2(pl.y(), pl.x()) + kPi) * r;
        hit->face_v = pl.z() + hz;
        hit->material = p.material;
      } else {
        hit->normal = Eigen::Vector3d(0, 0, pl.z() > 0 ? 1 : -1);
        hit->face_u = pl.x() + r;
        hit->face_v = pl.y() + r;
        hit->material = p.top_material;
      }
      if (hit->normal.dot(d) > 0) hit->normal = -hit->normal;
      return true;
    }
    case PrimitiveType::kEllipsoid: {
      const Eigen::Vector3d os = o.cwiseQuotient(p.half), ds = d.cwiseQuotient(p.half);
      const double a = ds.squaredNorm(), b = os.dot(ds), c = os.squaredNorm() - 1.0;
      const double disc = b * b - a * c;
      if (disc < 0) return false;
      const double sq = std::sqrt(disc);
      double t = (-b - sq) / a;
      if (!(t > t_min)) t = (-b + sq) / a;
      if (!(t > t_min && t < t_max)) return false;
      if (!hit) return true;
      const Eigen::Vector3d pl = o + t * d;
      hit->t = t;
      hit->point = ray.origin + t * d;
      hit->normal = pl.cwiseQuotient(p.half.cwiseProduct(p.half)).normalized();
      if (hit->normal.dot(d) > 0) hit->normal = -hit->normal;
      hit->face = 0;
      hit->face_u = (std::atan2(pl.y(), pl.x()) + kPi) * 0.5 * (p.half.x() + p.half.y());
      hit->face_v = pl.z() + p.half.z();
      hit->material = p.material;
      return true;
    }
  }
  return false;
}

bool Scene::Intersect(const Ray& ray, double t_min, double t_max, Hit* hit) const {
  bool found = false;
  // The ground first: it bounds the search for everything below the horizon.
  if (ray.dir.z() < 0 && ray.origin.z() > 0) {
    const double t = -ray.origin.z() / ray.dir.z();
    if (t > t_min && t < t_max) {
      t_max = t;
      hit->t = t;
      hit->point = ray.origin + t * ray.dir;
      hit->point.z() = 0.0;
      hit->normal = Eigen::Vector3d(0, 0, 1);
      hit->material = -1;
      hit->primitive = -1;
      hit->face = 0;
      hit->face_u = hit->point.x();
      hit->face_v = hit->point.y();
      found = true;
    }
  }
  bvh_.Closest(ray, &t_max, [&](int id, double* tm) {
    const Primitive& p = primitives_[static_cast<size_t>(id)];
    if (IntersectPrimitive(p, ray, t_min, *tm, hit)) {
      *tm = hit->t;
      hit->primitive = id;
      found = true;
      return true;
    }
    return false;
  });
  return found;
}

bool Scene::Occluded(const Ray& ray, double t_min, double t_max) const {
  return bvh_.Any(ray, t_max, [&](int id, double tm) {
    return IntersectPrimitive(primitives_[static_cast<size_t>(id)], ray, t_min, tm, nullptr);
  });
}

}  // namespace noctua::synth
