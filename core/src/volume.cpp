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

double dice_in_reference_box(const Mask& a, const Mask& b, int margin) {
  if (a.dims != b.dims || a.voxels.size() != b.voxels.size())
    throw InvalidInputError("dice", "masks are on different grids");
  Index3 lo{b.dims[0], b.dims[1], b.dims[2]}, hi{-1, -1, -1};
  for (std::int64_t k = 0; k < b.dims[2]; ++k)
    for (std::int64_t j = 0; j < b.dims[1]; ++j)
      for (std::int64_t i = 0; i < b.dims[0]; ++i)
        if (b.at(i, j, k)) {
          const Index3 v{i, j, k};
          for (int c = 0; c < 3; ++c) {
            lo[c] = std::min(lo[c], v[c]);
            hi[c] = std::max(hi[c], v[c]);
          }
        }
  if (hi[0] < 0) return dice(a, b);
  std::size_t na = 0, nb = 0, both = 0;
  for (std::int64_t k = std::max<std::int64_t>(0, lo[2] - margin); k <= std::min(b.dims[2] - 1, hi[2] + margin); ++k)
    for (std::int64_t j = std::max<std::int64_t>(0, lo[1] - margin); j <= std::min(b.dims[1] - 1, hi[1] + margin); ++j)
      for (std::int64_t i = std::max<std::int64_t>(0, lo[0] - margin); i <= std::min(b.dims[0] - 1, hi[0] + margin); ++i) {
        const bool ia = a.at(i, j, k) != 0, ib = b.at(i, j, k) != 0;
        na += ia;
        nb += ib;
        both += ia && ib;
      }
  return na + nb == 0 ? 1.0 : 2.0 * static_cast<double>(both) / static_cast<double>(na + nb);
}

}  // namespace gwsim
