#include "gwsim/core/mesh.h"

#include <Eigen/Geometry>

#include <algorithm>
#include <numeric>
#include <unordered_map>

namespace gwsim {

Box3 bounding_box(const TriangleMesh& mesh) {
  Box3 box;
  if (mesh.vertices.empty()) return box;
  box.min = box.max = mesh.vertices.front();
  for (const auto& v : mesh.vertices) {
    box.min = box.min.cwiseMin(v);
    box.max = box.max.cwiseMax(v);
  }
  return box;
}

double surface_area(const TriangleMesh& mesh) {
  double area = 0.0;
  for (const auto& f : mesh.faces) {
    const auto& a = mesh.vertices[f[0]];
    area += 0.5 * (mesh.vertices[f[1]] - a).cross(mesh.vertices[f[2]] - a).norm();
  }
  return area;
}

double enclosed_volume(const TriangleMesh& mesh) {
  double six_v = 0.0;
  for (const auto& f : mesh.faces)
    six_v += mesh.vertices[f[0]].dot(mesh.vertices[f[1]].cross(mesh.vertices[f[2]]));
  return six_v / 6.0;
}

namespace {

struct DisjointSets {
  std::vector<std::size_t> parent;
  explicit DisjointSets(std::size_t n) : parent(n) { std::iota(parent.begin(), parent.end(), 0); }
  std::size_t find(std::size_t x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  }
  void unite(std::size_t a, std::size_t b) { parent[find(a)] = find(b); }
};

}  // namespace

MeshTopology analyze_topology(const TriangleMesh& mesh) {
  MeshTopology topo;
  topo.face_count = mesh.faces.size();
  // Undirected edge key -> (faces using it, net direction count, one face).
  struct EdgeUse {
    int faces = 0;
    int forward = 0;  // traversals low->high
    std::size_t first_face = 0;
  };
  std::unordered_map<std::uint64_t, EdgeUse> edges;
  edges.reserve(mesh.faces.size() * 2);
  std::vector<char> referenced(mesh.vertices.size(), 0);
  DisjointSets face_sets(mesh.faces.size());
  for (std::size_t fi = 0; fi < mesh.faces.size(); ++fi) {
    const auto& f = mesh.faces[fi];
    for (int c = 0; c < 3; ++c) {
      const auto a = static_cast<std::uint32_t>(f[c]), b = static_cast<std::uint32_t>(f[(c + 1) % 3]);
      referenced[a] = 1;
      const std::uint64_t key = (std::uint64_t{std::min(a, b)} << 32) | std::max(a, b);
      auto [it, fresh] = edges.try_emplace(key);
      if (fresh) it->second.first_face = fi;
      else face_sets.unite(fi, it->second.first_face);
      it->second.faces += 1;
      it->second.forward += a < b ? 1 : 0;
    }
  }
  topo.vertex_count = static_cast<std::size_t>(std::count(referenced.begin(), referenced.end(), 1));
  topo.edge_count = edges.size();
  std::unordered_map<std::uint32_t, std::vector<std::uint32_t>> boundary_adjacency;
  for (const auto& [key, use] : edges) {
    if (use.faces == 1) {
      ++topo.boundary_edges;
      const auto a = static_cast<std::uint32_t>(key >> 32), b = static_cast<std::uint32_t>(key & 0xffffffffu);
      boundary_adjacency[a].push_back(b);
      boundary_adjacency[b].push_back(a);
    } else if (use.faces > 2) {
      ++topo.non_manifold_edges;
    } else if (use.forward != 1) {
      ++topo.misoriented_edges;
    }
  }
  // Boundary loops: connected components of the boundary-edge graph.
  std::unordered_map<std::uint32_t, char> seen;
  for (const auto& [start, _] : boundary_adjacency) {
    if (seen[start]) continue;
    ++topo.boundary_loops;
    std::vector<std::uint32_t> stack{start};
    seen[start] = 1;
    while (!stack.empty()) {
      const auto v = stack.back();
      stack.pop_back();
      for (auto w : boundary_adjacency[v])
        if (!seen[w]) {
          seen[w] = 1;
          stack.push_back(w);
        }
    }
  }
  for (std::size_t fi = 0; fi < mesh.faces.size(); ++fi) topo.components += face_sets.find(fi) == fi;
  topo.euler_characteristic = static_cast<long>(topo.vertex_count) - static_cast<long>(topo.edge_count) +
                              static_cast<long>(topo.face_count);
  return topo;
}

Eigen::Vector3d closest_point_on_triangle(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                                          const Eigen::Vector3d& c) {
  const Eigen::Vector3d ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return a;
  const Eigen::Vector3d bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return b;
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return a + (d1 / (d1 - d3)) * ab;
  const Eigen::Vector3d cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return c;
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) return a + (d2 / (d2 - d6)) * ac;
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) return b + ((d4 - d3) / ((d4 - d3) + (d5 - d6))) * (c - b);
  const double denom = 1.0 / (va + vb + vc);
  return a + ab * (vb * denom) + ac * (vc * denom);
}

}  // namespace gwsim
