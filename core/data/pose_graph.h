// The VT&R pose graph of a dataset: vertices (run, pose) joined by the vehicle-frame edges of
// the transforms files, traversable both ways (an edge T_other_own also gives
// T_own_other = T^-1).
// Thread-safety: immutable after Build; const methods may be called concurrently.
#ifndef NOCTUA_CORE_DATA_POSE_GRAPH_H_
#define NOCTUA_CORE_DATA_POSE_GRAPH_H_

#include <unordered_map>
#include <utility>
#include <vector>

#include "core/data/utias_layout.h"
#include "core/geometry/se3.h"
#include "core/util/status.h"

namespace noctua {

class PoseGraph {
 public:
  // From validated edges (ReadUtiasDataset's). INVALID_ARGUMENT for an edge that joins a
  // vertex to itself or a pair of vertices joined twice.
  static StatusOr<PoseGraph> Build(const std::vector<PoseGraphEdge>& edges);
  static StatusOr<PoseGraph> FromDataset(const UtiasDataset& dataset) {
    return Build(dataset.AllEdges());
  }

  bool Contains(VertexId v) const { return index_.count(v) > 0; }
  size_t num_vertices() const { return vertices_.size(); }
  size_t num_edges() const { return num_edges_; }
  const std::vector<VertexId>& vertices() const { return vertices_; }  // ascending
  std::vector<VertexId> RunVertices(int run) const;                    // ascending pose

  // Every vertex within `radius` edges of v (v itself excluded) with its distance, in
  // breadth-first order (nearest first; ties by ascending vertex). Empty for an unknown v.
  std::vector<std::pair<VertexId, int>> Neighbours(VertexId v, int radius) const;

  // Fewest edges between a and b; NOT_FOUND when one is missing or they are not connected.
  StatusOr<int> TopologicalDistance(VertexId a, VertexId b) const;

  // T_to_from in vehicle frames (p_to = T p_from), composed along a shortest path (the first
  // found breadth-first, neighbours in ascending order, so the result is deterministic).
  // NOT_FOUND as for TopologicalDistance.
  StatusOr<SE3> Transform(VertexId from, VertexId to) const;

 private:
  struct Link {
    int to;
    SE3 T_to_this;  // p_to = T p_this
  };
  // Breadth-first from `from` until `to` (or all within max_depth when to < 0); parent links.
  std::vector<int> Search(int from, int to, int max_depth, std::vector<int>* depth) const;
  StatusOr<std::pair<int, int>> Indices(VertexId a, VertexId b) const;

  std::vector<VertexId> vertices_;
  std::unordered_map<VertexId, int, VertexIdHash> index_;
  std::vector<std::vector<Link>> links_;  // sorted by the neighbour's VertexId
  size_t num_edges_ = 0;
};

}  // namespace noctua

#endif  // NOCTUA_CORE_DATA_POSE_GRAPH_H_
