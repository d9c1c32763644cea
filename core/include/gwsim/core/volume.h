#pragma once
// Voxel volumes in a world frame (millimetres, LPS as in DICOM/ITK).

#include <Eigen/Core>
#include <Eigen/LU>

#include <array>
#include <cmath>
#include <cstdint>
#include <vector>

namespace gwsim {

/// Voxel index triple (i, j, k); i varies fastest in memory.
using Index3 = std::array<std::int64_t, 3>;

/// A regular voxel grid with its placement in the world.
///
/// World point of continuous index ijk: origin_mm + direction * diag(spacing_mm) * ijk.
/// The world frame inside gwsim is always LPS (DICOM/ITK): readers of RAS formats (NIfTI)
/// convert on the way in, and writers convert on the way out when asked for RAS.
/// Voxel centres sit at integer indices.
template <class T>
struct Volume {
  Index3 dims{0, 0, 0};                                         ///< voxels along i, j, k
  Eigen::Vector3d spacing_mm{1.0, 1.0, 1.0};                    ///< voxel size along i, j, k (mm)
  Eigen::Vector3d origin_mm{0.0, 0.0, 0.0};                     ///< world position of voxel (0,0,0)
  Eigen::Matrix3d direction = Eigen::Matrix3d::Identity();      ///< columns: world axes of i, j, k
  std::vector<T> voxels;                                        ///< dims[0]*dims[1]*dims[2] values

  std::size_t voxel_count() const {
    return static_cast<std::size_t>(dims[0]) * static_cast<std::size_t>(dims[1]) *
           static_cast<std::size_t>(dims[2]);
  }
  bool empty() const { return voxel_count() == 0; }
  bool contains(std::int64_t i, std::int64_t j, std::int64_t k) const {
    return i >= 0 && j >= 0 && k >= 0 && i < dims[0] && j < dims[1] && k < dims[2];
  }
  std::size_t linear_index(std::int64_t i, std::int64_t j, std::int64_t k) const {
    return static_cast<std::size_t>(i) +
           static_cast<std::size_t>(dims[0]) *
               (static_cast<std::size_t>(j) + static_cast<std::size_t>(dims[1]) * static_cast<std::size_t>(k));
  }
  T& at(std::int64_t i, std::int64_t j, std::int64_t k) { return voxels[linear_index(i, j, k)]; }
  const T& at(std::int64_t i, std::int64_t j, std::int64_t k) const { return voxels[linear_index(i, j, k)]; }

  /// Affine map index -> world (mm): the 3x3 part is direction * diag(spacing).
  Eigen::Matrix3d index_to_world_linear() const { return direction * spacing_mm.asDiagonal(); }
  Eigen::Vector3d index_to_world(const Eigen::Vector3d& ijk) const {
    return origin_mm + index_to_world_linear() * ijk;
  }
  /// Continuous index of a world point (mm). Precondition: direction is invertible.
  Eigen::Vector3d world_to_index(const Eigen::Vector3d& p_mm) const {
    return index_to_world_linear().inverse() * (p_mm - origin_mm);
  }
  /// Nearest voxel of a world point (may lie outside the grid: check contains()).
  Index3 nearest_voxel(const Eigen::Vector3d& p_mm) const {
    const Eigen::Vector3d c = world_to_index(p_mm);
    return {static_cast<std::int64_t>(std::floor(c.x() + 0.5)), static_cast<std::int64_t>(std::floor(c.y() + 0.5)),
            static_cast<std::int64_t>(std::floor(c.z() + 0.5))};
  }
  double voxel_volume_mm3() const { return spacing_mm.prod(); }

  /// Same grid and placement, values reset to `fill`.
  template <class U>
  Volume<U> same_grid(U fill = U{}) const {
    Volume<U> out;
    out.dims = dims;
    out.spacing_mm = spacing_mm;
    out.origin_mm = origin_mm;
    out.direction = direction;
    out.voxels.assign(voxel_count(), fill);
    return out;
  }
};

/// Image intensities (Hounsfield units for CT, arbitrary for MR), as float.
using ImageVolume = Volume<float>;

/// Binary lumen mask: 1 inside the lumen, 0 outside.
using Mask = Volume<std::uint8_t>;

/// Number of voxels set in a mask.
std::size_t count_inside(const Mask& mask);

/// True when the world point (mm) falls in a voxel set in the mask (nearest voxel).
/// Points outside the grid are outside the lumen.
bool is_inside(const Mask& mask, const Eigen::Vector3d& p_mm);

/// Dice coefficient 2|A∩B| / (|A|+|B|) of two masks on the same grid.
/// Throws InvalidInputError when the grids differ in dims. Returns 1 for two empty masks.
double dice(const Mask& a, const Mask& b);

/// Dice of `result` and `reference` counted only inside the bounding box of the reference's
/// voxels grown by `margin_vox` voxels: the fair score when the reference segmentation covers
/// a region of interest only. Plain dice() for an empty reference. Throws as dice().
double dice_in_reference_box(const Mask& result, const Mask& reference, int margin_vox = 3);

/// Converts a point between LPS and RAS (both flip x and y: the map is its own inverse).
inline Eigen::Vector3d lps_ras_flip(const Eigen::Vector3d& p) { return {-p.x(), -p.y(), p.z()}; }

}  // namespace gwsim
