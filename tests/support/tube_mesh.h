#pragma once
// Analytic surface meshes of segmentation::TubeModel fixtures, for tests and benches that need a
// vessel wall without the CGAL surface pipeline.
//  - sweep_tube_mesh: circles swept along one branch's axis (straight / torus), capped ends;
//    vertices lie on the analytic wall, so the mesh is the inscribed polygonal tube.
//  - sdf_tube_mesh: marching tetrahedra on the model's signed distance (any tree, e.g. the Y).

#include <gwsim/core/mesh.h>
#include <gwsim/segmentation/phantom.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <vector>

namespace gwsim::test {

/// Sweeps `around` vertices per ring along `branch`'s axis, rings at most `ring_spacing_mm`
/// apart (the axis polyline is subdivided), with fan caps at both ends. Outward orientation.
inline TriangleMesh sweep_tube_mesh(const segmentation::TubeBranch& branch, int around, double ring_spacing_mm) {
  std::vector<Eigen::Vector3d> axis;
  std::vector<double> radius;
  for (std::size_t i = 0; i + 1 < branch.axis_mm.size(); ++i) {
    const Eigen::Vector3d a = branch.axis_mm[i], b = branch.axis_mm[i + 1];
    const int pieces = std::max(1, static_cast<int>(std::ceil((b - a).norm() / ring_spacing_mm)));
    for (int k = 0; k < pieces; ++k) {
      const double t = static_cast<double>(k) / pieces;
      axis.push_back(a + t * (b - a));
      radius.push_back(branch.radius_mm[i] + t * (branch.radius_mm[i + 1] - branch.radius_mm[i]));
    }
  }
  axis.push_back(branch.axis_mm.back());
  radius.push_back(branch.radius_mm.back());
  const int rings = static_cast<int>(axis.size());
  TriangleMesh mesh;
  Eigen::Vector3d normal;
  for (int i = 0; i < rings; ++i) {
    const Eigen::Vector3d tangent =
        (axis[std::min(i + 1, rings - 1)] - axis[std::max(i - 1, 0)]).normalized();
    if (i == 0) {
      const Eigen::Vector3d a = std::abs(tangent.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
      normal = (a - a.dot(tangent) * tangent).normalized();
    } else {
      normal = (normal - normal.dot(tangent) * tangent).normalized();
    }
    const Eigen::Vector3d binormal = tangent.cross(normal);
    for (int k = 0; k < around; ++k) {
      const double phi = 2 * std::numbers::pi * k / around;
      mesh.vertices.push_back(axis[i] + radius[i] * (std::cos(phi) * normal + std::sin(phi) * binormal));
    }
  }
  auto v = [&](int ring, int k) { return static_cast<std::int32_t>(ring * around + (k % around)); };
  for (int i = 0; i + 1 < rings; ++i)
    for (int k = 0; k < around; ++k) {
      mesh.faces.push_back({v(i, k), v(i + 1, k + 1), v(i + 1, k)});
      mesh.faces.push_back({v(i, k), v(i, k + 1), v(i + 1, k + 1)});
    }
  const auto c0 = static_cast<std::int32_t>(mesh.vertices.size());
  mesh.vertices.push_back(axis.front());
  const auto c1 = static_cast<std::int32_t>(mesh.vertices.size());
  mesh.vertices.push_back(axis.back());
  for (int k = 0; k < around; ++k) {
    mesh.faces.push_back({c0, v(0, k + 1), v(0, k)});
    mesh.faces.push_back({c1, v(rings - 1, k), v(rings - 1, k + 1)});
  }
  return mesh;
}

/// Marching tetrahedra (6 per cube) of model.signed_distance on a grid of `spacing_mm` over the
/// model's bounds. A triangle soup (vertices not shared), oriented outward.
inline TriangleMesh sdf_tube_mesh(const segmentation::TubeModel& model, double spacing_mm) {
  Eigen::Vector3d lo, hi;
  model.bounds(lo, hi);
  lo.array() -= 2 * spacing_mm;
  hi.array() += 2 * spacing_mm;
  const Eigen::Vector3i n = ((hi - lo) / spacing_mm).array().ceil().cast<int>() + 1;
  std::vector<double> f(static_cast<std::size_t>(n.x()) * n.y() * n.z());
  auto id = [&](int i, int j, int k) { return static_cast<std::size_t>(i) + n.x() * (static_cast<std::size_t>(j) + n.y() * k); };
  auto pt = [&](int i, int j, int k) { return Eigen::Vector3d(lo + spacing_mm * Eigen::Vector3d(i, j, k)); };
  for (int k = 0; k < n.z(); ++k)
    for (int j = 0; j < n.y(); ++j)
      for (int i = 0; i < n.x(); ++i) f[id(i, j, k)] = model.signed_distance(pt(i, j, k));
  TriangleMesh mesh;
  auto emit = [&](Eigen::Vector3d a, Eigen::Vector3d b, Eigen::Vector3d c, const Eigen::Vector3d& outward) {
    if ((b - a).cross(c - a).dot(outward) < 0) std::swap(b, c);
    const auto base = static_cast<std::int32_t>(mesh.vertices.size());
    mesh.vertices.push_back(a);
    mesh.vertices.push_back(b);
    mesh.vertices.push_back(c);
    mesh.faces.push_back({base, base + 1, base + 2});
  };
  static const int perms[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
  for (int k = 0; k + 1 < n.z(); ++k)
    for (int j = 0; j + 1 < n.y(); ++j)
      for (int i = 0; i + 1 < n.x(); ++i) {
        for (const auto& perm : perms) {
          int c[3] = {0, 0, 0};
          Eigen::Vector3d p[4];
          double v[4];
          for (int q = 0; q < 4; ++q) {
            if (q > 0) c[perm[q - 1]] = 1;
            p[q] = pt(i + c[0], j + c[1], k + c[2]);
            v[q] = f[id(i + c[0], j + c[1], k + c[2])];
          }
          int in[4], out[4], ni = 0, no = 0;
          for (int q = 0; q < 4; ++q) (v[q] < 0 ? in[ni++] : out[no++]) = q;
          if (ni == 0 || no == 0) continue;
          auto cross = [&](int a, int b) { return Eigen::Vector3d(p[a] + v[a] / (v[a] - v[b]) * (p[b] - p[a])); };
          Eigen::Vector3d cin = Eigen::Vector3d::Zero(), cout = Eigen::Vector3d::Zero();
          for (int q = 0; q < ni; ++q) cin += p[in[q]] / ni;
          for (int q = 0; q < no; ++q) cout += p[out[q]] / no;
          const Eigen::Vector3d outward = cout - cin;
          if (ni == 1) emit(cross(in[0], out[0]), cross(in[0], out[1]), cross(in[0], out[2]), outward);
          else if (no == 1) emit(cross(in[0], out[0]), cross(in[1], out[0]), cross(in[2], out[0]), outward);
          else {
            const Eigen::Vector3d a = cross(in[0], out[0]), b = cross(in[0], out[1]), c2 = cross(in[1], out[1]),
                                  d = cross(in[1], out[0]);
            emit(a, b, c2, outward);
            emit(a, c2, d, outward);
          }
        }
      }
  return mesh;
}

}  // namespace gwsim::test
