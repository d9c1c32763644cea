// Plain mesh helpers shared by the surface and centerline code (no CGAL).

#include "geometry_internal.h"

#include <gwsim/core/error.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <map>
#include <numeric>
#include <unordered_map>

namespace gwsim::geometry::detail {

void validate_mesh(const TriangleMesh& mesh, const std::string& what) {
  const auto nv = static_cast<std::int64_t>(mesh.vertices.size());
  for (const auto& p : mesh.vertices)
    if (!p.allFinite()) throw InvalidInputError(what, "vertex with a non-finite coordinate");
  for (const auto& f : mesh.faces) {
    for (int k = 0; k < 3; ++k)
      if (f[k] < 0 || f[k] >= nv) throw InvalidInputError(what, "face index out of range");
    if (f[0] == f[1] || f[1] == f[2] || f[0] == f[2]) throw InvalidInputError(what, "face with a repeated vertex");
  }
}

namespace {
std::uint64_t edge_key(std::int32_t a, std::int32_t b) {
  if (a > b) std::swap(a, b);
  return (std::uint64_t(std::uint32_t(a)) << 32) | std::uint32_t(b);
}

int find_root(std::vector<int>& parent, int x) {
  while (parent[x] != x) {
    parent[x] = parent[parent[x]];
    x = parent[x];
  }
  return x;
}
}  // namespace

std::vector<int> face_components(const TriangleMesh& mesh, std::size_t* count) {
  const int nf = static_cast<int>(mesh.faces.size());
  std::vector<int> parent(nf);
  std::iota(parent.begin(), parent.end(), 0);
  std::unordered_map<std::uint64_t, int> first_face;
  first_face.reserve(mesh.faces.size() * 2);
  for (int f = 0; f < nf; ++f)
    for (int k = 0; k < 3; ++k) {
      const auto key = edge_key(mesh.faces[f][k], mesh.faces[f][(k + 1) % 3]);
      auto [it, inserted] = first_face.try_emplace(key, f);
      if (!inserted) {
        const int a = find_root(parent, f), b = find_root(parent, it->second);
        if (a != b) parent[a] = b;
      }
    }
  std::vector<int> label(nf, -1);
  std::unordered_map<int, int> root_label;
  for (int f = 0; f < nf; ++f) {
    const int r = find_root(parent, f);
    auto [it, inserted] = root_label.try_emplace(r, static_cast<int>(root_label.size()));
    label[f] = it->second;
  }
  if (count) *count = root_label.size();
  return label;
}

TriangleMesh keep_faces(const TriangleMesh& mesh, const std::vector<char>& keep) {
  TriangleMesh out;
  std::vector<std::int32_t> remap(mesh.vertices.size(), -1);
  for (std::size_t f = 0; f < mesh.faces.size(); ++f) {
    if (!keep[f]) continue;
    std::array<std::int32_t, 3> tri{};
    for (int k = 0; k < 3; ++k) {
      auto& r = remap[mesh.faces[f][k]];
      if (r < 0) {
        r = static_cast<std::int32_t>(out.vertices.size());
        out.vertices.push_back(mesh.vertices[mesh.faces[f][k]]);
      }
      tri[k] = r;
    }
    out.faces.push_back(tri);
  }
  return out;
}

TriangleMesh largest_component(const TriangleMesh& mesh) {
  std::size_t count = 0;
  const auto label = face_components(mesh, &count);
  if (count <= 1) return keep_faces(mesh, std::vector<char>(mesh.faces.size(), 1));
  std::vector<double> area(count, 0.0);
  for (std::size_t f = 0; f < mesh.faces.size(); ++f) {
    const auto& t = mesh.faces[f];
    area[label[f]] += 0.5 * (mesh.vertices[t[1]] - mesh.vertices[t[0]]).cross(mesh.vertices[t[2]] - mesh.vertices[t[0]]).norm();
  }
  const int best = static_cast<int>(std::max_element(area.begin(), area.end()) - area.begin());
  std::vector<char> keep(mesh.faces.size());
  for (std::size_t f = 0; f < mesh.faces.size(); ++f) keep[f] = label[f] == best;
  return keep_faces(mesh, keep);
}

TriangleMesh clip_by_plane(const TriangleMesh& mesh, const Eigen::Vector3d& n, double d, double snap_mm) {
  // Signed side of each vertex; near-plane vertices snap onto it so no sliver faces appear.
  TriangleMesh work = mesh;
  std::vector<double> s(work.vertices.size());
  bool any_below = false;
  for (std::size_t v = 0; v < work.vertices.size(); ++v) {
    s[v] = n.dot(work.vertices[v]) - d;
    if (std::abs(s[v]) < snap_mm) {
      work.vertices[v] -= s[v] * n;
      s[v] = 0.0;
    }
    any_below = any_below || s[v] < 0.0;
  }
  if (!any_below) return keep_faces(work, std::vector<char>(work.faces.size(), 1));

  std::map<std::pair<std::int32_t, std::int32_t>, std::int32_t> cut_vertex;
  auto cut = [&](std::int32_t a, std::int32_t b) {
    const auto key = std::minmax(a, b);
    auto it = cut_vertex.find(key);
    if (it != cut_vertex.end()) return it->second;
    const double t = s[a] / (s[a] - s[b]);
    const auto idx = static_cast<std::int32_t>(work.vertices.size());
    work.vertices.push_back(work.vertices[a] + t * (work.vertices[b] - work.vertices[a]));
    s.push_back(0.0);
    cut_vertex.emplace(key, idx);
    return idx;
  };
  std::vector<std::array<std::int32_t, 3>> faces;
  faces.reserve(work.faces.size());
  for (const auto& f : work.faces) {
    int below = 0, above = 0;
    for (int k = 0; k < 3; ++k) {
      below += s[f[k]] < 0;
      above += s[f[k]] > 0;
    }
    if (below == 0) {
      faces.push_back(f);
      continue;
    }
    if (above == 0) continue;
    // Rotate so the polygon walk starts anywhere; build the kept polygon in order.
    std::vector<std::int32_t> poly;
    for (int k = 0; k < 3; ++k) {
      const auto a = f[k], b = f[(k + 1) % 3];
      if (s[a] >= 0) poly.push_back(a);
      if ((s[a] > 0 && s[b] < 0) || (s[a] < 0 && s[b] > 0)) poly.push_back(cut(a, b));
    }
    for (std::size_t k = 1; k + 1 < poly.size(); ++k) faces.push_back({poly[0], poly[k], poly[k + 1]});
  }
  work.faces = std::move(faces);
  return keep_faces(work, std::vector<char>(work.faces.size(), 1));
}

}  // namespace gwsim::geometry::detail
