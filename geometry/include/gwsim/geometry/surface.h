#pragma once
// Mask -> closed triangle surface of the lumen (CGAL Mesh_3 on a smoothed image, then
// isotropic remeshing). The paper builds its vessel wall this way before navigation (Sec. 2.1).

#include <gwsim/core/mesh.h>
#include <gwsim/core/volume.h>

#include <Eigen/Core>

#include <cstddef>
#include <cstdint>

namespace gwsim::geometry {

/// How surface_from_mask meshes a mask. Lengths in millimetres.
struct SurfaceOptions {
  /// Gaussian smoothing of the binary mask before taking its iso-surface, per axis in voxels
  /// of that axis (removes voxel staircases). 0 = mesh the trilinear binary image as is.
  double smoothing_sigma_voxels = 1.0;
  /// Iso-value of the smoothed mask (0..1) taken as the wall.
  double iso_value = 0.5;
  /// Mesh_3 facet criteria: minimum facet angle (degrees, <= 30 guarantees termination),
  /// Delaunay-ball radius (0 = auto: 0.75 x the remeshing edge, or one voxel),
  /// and surface approximation distance (0 = auto: 0.1 x the smallest spacing).
  double facet_angle_deg = 30.0;
  double facet_size_mm = 0.0;
  double facet_distance_mm = 0.0;
  /// Isotropic remeshing target edge length (mm); 0 disables remeshing.
  double target_edge_mm = 0.8;
  /// When > 0, the remeshing edge length is chosen to give about this many triangles
  /// (overrides target_edge_mm). The paper's patient mesh had 11,172 triangles.
  std::size_t target_triangles = 0;
  int remesh_iterations = 3;
  int relaxation_steps = 1;  ///< tangential relaxation steps per remeshing iteration
  /// Cut the surface at the grid's boundary planes (at the centres of the boundary voxels)
  /// where the mask touches them, leaving open ends like a real vessel export.
  bool open_ends = false;
  /// Keep every connected component (default: only the largest one).
  bool keep_all_components = false;
  /// Refuse to build more than this many Delaunay vertices (a bound on time and memory).
  std::size_t max_mesh_vertices = 3'000'000;
  std::uint32_t random_seed = 1;  ///< Mesh_3 is randomised; fixed seed = reproducible output
};

/// A remeshing edge length suited to a mask of this voxel size (mm): max(0.8, 1.2 x the
/// geometric mean spacing). Meshing finer than the voxels adds triangles and time, not detail.
double edge_for_spacing_mm(const Eigen::Vector3d& spacing_mm);

/// What surface_from_mask built.
struct SurfaceReport {
  std::size_t triangles = 0;
  std::size_t vertices = 0;
  std::size_t mask_components = 0;   ///< 26-connected components of the input mask
  std::size_t components = 0;        ///< face-connected components of the output
  long euler_characteristic = 0;     ///< V - E + F
  long genus = 0;                    ///< (2 - euler - boundary_loops) / 2 for one component
  std::size_t boundary_loops = 0;    ///< open ends (0 unless open_ends)
  bool watertight = false;
  bool manifold = false;
  bool consistently_oriented = false;
  double edge_length_mm = 0.0;       ///< remeshing target actually used (0: none)
  double area_mm2 = 0.0;
  double volume_mm3 = 0.0;           ///< enclosed volume (closed surfaces only)
  double seconds_preprocess = 0.0;   ///< components, crop, Gaussian smoothing
  double seconds_mesh3 = 0.0;        ///< CGAL Mesh_3 surface refinement
  double seconds_remesh = 0.0;       ///< isotropic remeshing
  double seconds_total = 0.0;
};

/// Closed (or, with open_ends, cut) lumen surface of a binary mask, in the mask's world frame
/// (LPS, mm: spacing, origin and direction honoured; orientation fixed for det(direction) < 0).
/// The surface is manifold, watertight unless open_ends, consistently oriented with outward
/// normals. A mask touching the grid border still gives a closed surface (the image is padded).
/// Throws InvalidInputError for an empty grid, a mask with no voxel set, inconsistent voxel
/// storage, bad spacing/direction or bad options.
TriangleMesh surface_from_mask(const Mask& mask, const SurfaceOptions& options = {},
                               SurfaceReport* report = nullptr);

}  // namespace gwsim::geometry
