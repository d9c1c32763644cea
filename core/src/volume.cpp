#include "gwsim/core/volume.h"

#include "gwsim/core/error.h"

#include <algorithm>

namespace gwsim {

std::size_t count_inside(const Mask& mask) {
  return static_cast<std::size_t>(
      std::count_if(mask.voxels.begin(), mask.voxels.end(), [](std::uint8_t v) { return v != 0; }));
}

bool is_inside(const Mask& mask, const Eigen::Vector3d& p_mm) {
  const Index3 v = mask.nearest_voxel(p_mm);
  return mask.contains(v[0], v[1], v[2]) && mask.at(v[0], v[1], v[2]) != 0;
}

double dice(const Mask& a, const Mask& b) {
  if (a.dims != b.dims || a.voxels.size() != b.voxels.size())
    throw InvalidInputError("dice", "masks are on different grids");
  std::size_t na = 0, nb = 0, both = 0;
  for (std::size_t i = 0; i < a.voxels.size(); ++i) {
    const bool ia = a.voxels[i] != 0, ib = b.voxels[i] != 0;
    na += ia;
    nb += ib;
    both += ia && ib;
  }
  if (na + nb == 0) return 1.0;
  return 2.0 * static_cast<double>(both) / static_cast<double>(na + nb);
}

}  // namespace gwsim
