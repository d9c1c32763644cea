#pragma once
// A closed UV sphere mesh: a fixture with a known volume, distances and inside.

#include <gwsim/core/mesh.h>

#include <cmath>
#include <numbers>

namespace gwsim::test {

/// UV sphere of radius r (outward), `n` rings, centred at c.
inline TriangleMesh sphere_mesh(double r, int n, const Eigen::Vector3d& c = Eigen::Vector3d::Zero()) {
  const double pi = std::numbers::pi;
  TriangleMesh m;
  m.vertices.push_back(c + Eigen::Vector3d(0, 0, r));
  for (int i = 1; i < n; ++i)
    for (int j = 0; j < 2 * n; ++j) {
      const double th = pi * i / n, ph = pi * j / n;
      m.vertices.push_back(c + r * Eigen::Vector3d(std::sin(th) * std::cos(ph), std::sin(th) * std::sin(ph), std::cos(th)));
    }
  m.vertices.push_back(c + Eigen::Vector3d(0, 0, -r));
  const int south = static_cast<int>(m.vertices.size()) - 1;
  auto ring = [&](int i, int j) { return 1 + (i - 1) * 2 * n + (j % (2 * n)); };
  for (int j = 0; j < 2 * n; ++j) m.faces.push_back({0, ring(1, j), ring(1, j + 1)});
  for (int i = 1; i + 1 < n; ++i)
    for (int j = 0; j < 2 * n; ++j) {
      m.faces.push_back({ring(i, j), ring(i + 1, j), ring(i + 1, j + 1)});
      m.faces.push_back({ring(i, j), ring(i + 1, j + 1), ring(i, j + 1)});
    }
  for (int j = 0; j < 2 * n; ++j) m.faces.push_back({south, ring(n - 1, j + 1), ring(n - 1, j)});
  return m;
}

}  // namespace gwsim::test
