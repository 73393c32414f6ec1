#include "core/data/synth/bvh.h"

#include <cmath>
#include <numeric>

namespace noctua::synth {
namespace {
constexpr int kBins = 12;
constexpr int kMaxLeaf = 4;

float Down(double v) { return std::nextafter(static_cast<float>(v), -INFINITY); }
float Up(double v) { return std::nextafter(static_cast<float>(v), INFINITY); }
}  // namespace

void Bvh::Build(const std::vector<Aabb>& boxes) {
  nodes_.clear();
  order_.clear();
  if (boxes.empty()) return;
  std::vector<Eigen::Vector3d> centres(boxes.size());
  for (size_t i = 0; i < boxes.size(); ++i) centres[i] = boxes[i].Centre();
  std::vector<int> ids(boxes.size());
  std::iota(ids.begin(), ids.end(), 0);
  nodes_.reserve(2 * boxes.size());
  BuildRecursive(ids, 0, static_cast<int>(ids.size()), boxes, centres);
  order_ = ids;
}

int Bvh::BuildRecursive(std::vector<int>& ids, int begin, int end, const std::vector<Aabb>& boxes,
                        const std::vector<Eigen::Vector3d>& centres) {
  const int index = static_cast<int>(nodes_.size());
  nodes_.push_back(Node{});
  Aabb bounds, cbounds;
  for (int i = begin; i < end; ++i) {
    bounds.Extend(boxes[static_cast<size_t>(ids[static_cast<size_t>(i)])]);
    cbounds.Extend(centres[static_cast<size_t>(ids[static_cast<size_t>(i)])]);
  }
  auto set_bounds = [&](Node& n) {
    for (int a = 0; a < 3; ++a) {
      n.lo[a] = Down(bounds.lo[a]);
      n.hi[a] = Up(bounds.hi[a]);
    }
  };
  const int count = end - begin;
  // Coincident centres cannot be split: they make a leaf whatever their number.
  const Eigen::Vector3d extent = cbounds.hi - cbounds.lo;
  int axis = 0;
  if (extent.y() > extent[axis]) axis = 1;
  if (extent.z() > extent[axis]) axis = 2;
  if (count <= kMaxLeaf || extent[axis] < 1e-9) {
    Node& n = nodes_[static_cast<size_t>(index)];
    set_bounds(n);
    n.first = begin;
    n.count = count;
    return index;
  }
  // Binned SAH along the widest centre axis.
  struct Bin {
    Aabb box;
    int count = 0;
  };
  Bin bins[kBins];
  const double lo = cbounds.lo[axis], scale = kBins / extent[axis];
  auto bin_of = [&](int id) {
    return std::min(kBins - 1,
                    static_cast<int>((centres[static_cast<size_t>(id)][axis] - lo) * scale));
  };
  for (int i = begin; i < end; ++i) {
    const int id = ids[static_cast<size_t>(i)];
    Bin& b = bins[bin_of(id)];
    b.box.Extend(boxes[static_cast<size_t>(id)]);
    ++b.count;
  }
  double best_cost = std::numeric_limits<double>::infinity();
  int best_split = -1;
  for (int split = 1; split < kBins; ++split) {
    Aabb left, right;
    int nl = 0, nr = 0;
    for (int b = 0; b < split; ++b) {
      if (bins[b].count) left.Extend(bins[b].box);
      nl += bins[b].count;
    }
    for (int b = split; b < kBins; ++b) {
      if (bins[b].count) right.Extend(bins[b].box);
      nr += bins[b].count;
    }
    if (nl == 0 || nr == 0) continue;
    const double cost = nl * left.HalfArea() + nr * right.HalfArea();
    if (cost < best_cost) {
      best_cost = cost;
      best_split = split;
    }
  }
  int mid;
  if (best_split < 0) {
    mid = begin + count / 2;
    std::nth_element(ids.begin() + begin, ids.begin() + mid, ids.begin() + end, [&](int a, int b) {
      return centres[static_cast<size_t>(a)][axis] < centres[static_cast<size_t>(b)][axis];
    });
  } else {
    mid = static_cast<int>(std::partition(ids.begin() + begin, ids.begin() + end,
                                          [&](int id) { return bin_of(id) < best_split; }) -
                           ids.begin());
    if (mid == begin || mid == end) mid = begin + count / 2;
  }
  BuildRecursive(ids, begin, mid, boxes, centres);
  const int right = BuildRecursive(ids, mid, end, boxes, centres);
  Node& n = nodes_[static_cast<size_t>(index)];
  set_bounds(n);
  n.first = right;
  n.count = 0;
  n.axis = axis;
  return index;
}

}  // namespace noctua::synth
