// A bounding volume hierarchy over axis-aligned boxes (binned surface-area heuristic), with
// closest-hit and any-hit traversal. The caller owns the primitives and supplies a functor
// that intersects primitive i with the ray, shrinking t_max on a hit.
// Thread-safety: immutable after Build; traversals may run concurrently.
#ifndef NOCTUA_CORE_DATA_SYNTH_BVH_H_
#define NOCTUA_CORE_DATA_SYNTH_BVH_H_

#include <Eigen/Core>
#include <algorithm>
#include <cstdint>
#include <limits>
#include <vector>

namespace noctua::synth {

struct Aabb {
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector3d hi = Eigen::Vector3d::Constant(-std::numeric_limits<double>::infinity());
  void Extend(const Eigen::Vector3d& p) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  void Extend(const Aabb& b) {
    lo = lo.cwiseMin(b.lo);
    hi = hi.cwiseMax(b.hi);
  }
  Eigen::Vector3d Centre() const { return 0.5 * (lo + hi); }
  double HalfArea() const {
    const Eigen::Vector3d e = (hi - lo).cwiseMax(0.0);
    return e.x() * e.y() + e.y() * e.z() + e.z() * e.x();
  }
};

// A ray with its precomputed reciprocal direction.
struct Ray {
  Eigen::Vector3d origin;
  Eigen::Vector3d dir;  // need not be unit length; t is in units of |dir|
  Eigen::Vector3d inv_dir;
  Ray(const Eigen::Vector3d& o, const Eigen::Vector3d& d)
      : origin(o), dir(d), inv_dir(1.0 / d.x(), 1.0 / d.y(), 1.0 / d.z()) {}
};

class Bvh {
 public:
  // Builds over `boxes` (one per primitive).
  void Build(const std::vector<Aabb>& boxes);

  // Calls hit(prim, &t_max) for every primitive whose box the ray enters before t_max, nearest
  // boxes first; hit returns true when it found an intersection and lowered t_max.
  template <typename HitFn>
  void Closest(const Ray& ray, double* t_max, HitFn&& hit) const;
  // True as soon as hit(prim, t_max) reports any intersection before t_max.
  template <typename HitFn>
  bool Any(const Ray& ray, double t_max, HitFn&& hit) const;

  size_t num_nodes() const { return nodes_.size(); }

 private:
  struct Node {
    float lo[3], hi[3];
    int32_t first;  // leaf: first index into order_; inner: right child (left is this + 1)
    int32_t count;  // leaf: primitives (> 0); inner: 0, and axis in `axis`
    int32_t axis;
    int32_t pad;
  };
  int BuildRecursive(std::vector<int>& ids, int begin, int end, const std::vector<Aabb>& boxes,
                     const std::vector<Eigen::Vector3d>& centres);
  static bool Slab(const Node& n, const Ray& ray, double t_max, double* t_enter) {
    double t0 = 0.0, t1 = t_max;
    for (int a = 0; a < 3; ++a) {
      double ta = (n.lo[a] - ray.origin[a]) * ray.inv_dir[a];
      double tb = (n.hi[a] - ray.origin[a]) * ray.inv_dir[a];
      if (ta > tb) std::swap(ta, tb);
      t0 = ta > t0 ? ta : t0;
      t1 = tb < t1 ? tb : t1;
      if (t0 > t1) return false;
    }
    *t_enter = t0;
    return true;
  }

  std::vector<Node> nodes_;
  std::vector<int> order_;  // primitive ids in leaf order
};

template <typename HitFn>
void Bvh::Closest(const Ray& ray, double* t_max, HitFn&& hit) const {
  if (nodes_.empty()) return;
  int stack[96];
  int top = 0;
  double t_enter;
  if (!Slab(nodes_[0], ray, *t_max, &t_enter)) return;
  stack[top++] = 0;
  while (top > 0) {
    const Node& n = nodes_[static_cast<size_t>(stack[--top])];
    if (n.count > 0) {
      for (int i = 0; i < n.count; ++i) hit(order_[static_cast<size_t>(n.first + i)], t_max);
      continue;
    }
    const int self = static_cast<int>(&n - nodes_.data());
    int near = self + 1, far = n.first;
    if (ray.dir[n.axis] < 0) std::swap(near, far);
    double t_near, t_far;
    const bool hit_near = Slab(nodes_[static_cast<size_t>(near)], ray, *t_max, &t_near);
    const bool hit_far = Slab(nodes_[static_cast<size_t>(far)], ray, *t_max, &t_far);
    if (hit_near && hit_far) {
      if (t_far < t_near) std::swap(near, far);
      stack[top++] = far;
      stack[top++] = near;
    } else if (hit_near) {
      stack[top++] = near;
    } else if (hit_far) {
      stack[top++] = far;
    }
  }
}

template <typename HitFn>
bool Bvh::Any(const Ray& ray, double t_max, HitFn&& hit) const {
  if (nodes_.empty()) return false;
  int stack[96];
  int top = 0;
  double t_enter;
  if (!Slab(nodes_[0], ray, t_max, &t_enter)) return false;
  stack[top++] = 0;
  while (top > 0) {
    const Node& n = nodes_[static_cast<size_t>(stack[--top])];
    if (n.count > 0) {
      for (int i = 0; i < n.count; ++i) {
        if (hit(order_[static_cast<size_t>(n.first + i)], t_max)) return true;
      }
      continue;
    }
    const int self = static_cast<int>(&n - nodes_.data());
    if (Slab(nodes_[static_cast<size_t>(self + 1)], ray, t_max, &t_enter)) stack[top++] = self + 1;
    if (Slab(nodes_[static_cast<size_t>(n.first)], ray, t_max, &t_enter)) stack[top++] = n.first;
  }
  return false;
}

}  // namespace noctua::synth

#endif  // NOCTUA_CORE_DATA_SYNTH_BVH_H_
