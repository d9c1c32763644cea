#pragma once
// A closed axis-aligned box mesh: the simplest fixture with a known area, volume and inside.

#include <gwsim/core/mesh.h>

namespace gwsim::test {

/// Box [0,a]x[0,b]x[0,c] moved by `shift`: 8 vertices, 12 triangles oriented outward.
inline TriangleMesh box_mesh(double a, double b, double c, const Eigen::Vector3d& shift = Eigen::Vector3d::Zero()) {
  TriangleMesh m;
  for (int i = 0; i < 8; ++i)
    m.vertices.push_back(shift + Eigen::Vector3d((i & 1) ? a : 0, (i & 2) ? b : 0, (i & 4) ? c : 0));
  m.faces = {{0, 2, 1}, {1, 2, 3}, {4, 5, 6}, {5, 7, 6}, {0, 1, 4}, {1, 5, 4},
             {2, 6, 3}, {3, 6, 7}, {0, 4, 2}, {2, 4, 6}, {1, 3, 5}, {3, 7, 5}};
  return m;
}

}  // namespace gwsim::test
