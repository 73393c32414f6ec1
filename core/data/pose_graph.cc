#include "core/data/pose_graph.h"

#include <fmt/format.h>

#include <algorithm>
#include <deque>
#include <set>

namespace noctua {

StatusOr<PoseGraph> PoseGraph::Build(const std::vector<PoseGraphEdge>& edges) {
  PoseGraph g;
  std::set<VertexId> all;
  for (const PoseGraphEdge& e : edges) {
    all.insert(e.own);
    all.insert(e.other);
  }
  g.vertices_.assign(all.begin(), all.end());
  for (size_t i = 0; i < g.vertices_.size(); ++i) g.index_[g.vertices_[i]] = static_cast<int>(i);
  g.links_.resize(g.vertices_.size());
  std::set<std::pair<int, int>> joined;
  for (const PoseGraphEdge& e : edges) {
    const int a = g.index_.at(e.own), b = g.index_.at(e.other);
    if (a == b) {
      return InvalidArgumentError(fmt::format("edge joins vertex {} to itself", ToString(e.own)));
    }
    if (!joined.insert({std::min(a, b), std::max(a, b)}).second) {
      const std::string where = e.file.empty() ? "" : fmt::format("{}:{}: ", e.file, e.line);
      return InvalidArgumentError(
          fmt::format("{}vertices {} and {} are joined by more than one edge", where,
                      ToString(e.own), ToString(e.other)));
    }
    const SE3 T = e.T_other_own();
    g.links_[a].push_back(Link{b, T});
    g.links_[b].push_back(Link{a, T.Inverse()});
    ++g.num_edges_;
  }
  for (auto& l : g.links_) {
    std::sort(l.begin(), l.end(), [](const Link& x, const Link& y) { return x.to < y.to; });
  }
  return g;
}

std::vector<VertexId> PoseGraph::RunVertices(int run) const {
  std::vector<VertexId> out;
  auto it = std::lower_bound(vertices_.begin(), vertices_.end(), VertexId{run, INT32_MIN});
  for (; it != vertices_.end() && it->run == run; ++it) out.push_back(*it);
  return out;
}

std::vector<int> PoseGraph::Search(int from, int to, int max_depth, std::vector<int>* depth) const {
  std::vector<int> parent(vertices_.size(), -1);
  depth->assign(vertices_.size(), -1);
  (*depth)[from] = 0;
  std::deque<int> queue{from};
  while (!queue.empty()) {
    const int v = queue.front();
    queue.pop_front();
    if (v == to) break;
    if (max_depth >= 0 && (*depth)[v] >= max_depth) continue;
    for (const Link& l : links_[v]) {
      if ((*depth)[l.to] >= 0) continue;
      (*depth)[l.to] = (*depth)[v] + 1;
      parent[l.to] = v;
      queue.push_back(l.to);
    }
  }
  return parent;
}

std::vector<std::pair<VertexId, int>> PoseGraph::Neighbours(VertexId v, int radius) const {
  std::vector<std::pair<VertexId, int>> out;
  auto it = index_.find(v);
  if (it == index_.end() || radius < 1) return out;
  std::vector<int> depth;
  Search(it->second, -1, radius, &depth);
  for (size_t i = 0; i < depth.size(); ++i) {
    if (depth[i] > 0) out.emplace_back(vertices_[i], depth[i]);
  }
  std::stable_sort(out.begin(), out.end(),
                   [](const auto& a, const auto& b) { return a.second < b.second; });
  return out;
}

StatusOr<std::pair<int, int>> PoseGraph::Indices(VertexId a, VertexId b) const {
  auto ia = index_.find(a), ib = index_.find(b);
  if (ia == index_.end() || ib == index_.end()) {
    return NotFoundError(
        fmt::format("vertex {} is not in the pose graph", ToString(ia == index_.end() ? a : b)));
  }
  return std::make_pair(ia->second, ib->second);
}

StatusOr<int> PoseGraph::TopologicalDistance(VertexId a, VertexId b) const {
  NOCTUA_ASSIGN_OR_RETURN(auto ids, Indices(a, b));
  std::vector<int> depth;
  Search(ids.first, ids.second, -1, &depth);
  if (depth[ids.second] < 0) {
    return NotFoundError(fmt::format("no path between {} and {}", ToString(a), ToString(b)));
  }
  return depth[ids.second];
}

StatusOr<SE3> PoseGraph::Transform(VertexId from, VertexId to) const {
  NOCTUA_ASSIGN_OR_RETURN(auto ids, Indices(from, to));
  std::vector<int> depth;
  const std::vector<int> parent = Search(ids.first, ids.second, -1, &depth);
  if (depth[ids.second] < 0) {
    return NotFoundError(fmt::format("no path between {} and {}", ToString(from), ToString(to)));
  }
  // Walk back from `to`: T_to_from = T_to_p * T_p_from.
  SE3 T;  // T_v_from for the current v, built from the from-side
  std::vector<int> path;
  for (int v = ids.second; v != -1; v = parent[v]) path.push_back(v);
  std::reverse(path.begin(), path.end());  // from ... to
  for (size_t i = 1; i < path.size(); ++i) {
    const auto& links = links_[path[i - 1]];
    auto l = std::lower_bound(links.begin(), links.end(), path[i],
                              [](const Link& x, int id) { return x.to < id; });
    T = l->T_to_this * T;
  }
  return T;
}

}  // namespace noctua
