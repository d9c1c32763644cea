#pragma once
// Closed triangle surface -> binary lumen mask (the inverse of surface_from_mask), for vessels
// that come as meshes only (e.g. a simulator's collision mesh): navigation needs a lumen mask.

#include <gwsim/core/mesh.h>
#include <gwsim/core/volume.h>

#include <cstddef>

namespace gwsim::geometry {

struct MeshMaskOptions {
  /// Empty voxels added around the mesh's bounding box on every side.
  int padding_voxels = 2;
  /// Refuse grids with more voxels than this (a bound on memory: one byte per voxel).
  std::size_t max_voxels = std::size_t{1} << 31;
};

/// Binary mask (1 inside) of the region enclosed by a closed surface, on an axis-aligned grid of
/// isotropic voxels `spacing_mm` covering the mesh's bounding box (plus padding), identity
/// direction, in the mesh's frame (mm); the first voxel centre is half a voxel inside the
/// padded box's corner. A voxel is inside when its centre is: crossings of the
/// surface along each x-row of voxel centres are counted (parity), so face orientation does not
/// matter (inward-wound meshes work) and nested shells alternate. Rows are offset by a tiny
/// fraction of a voxel so they do not run through mesh edges of voxel-aligned meshes.
/// Precondition: the mesh is watertight (every edge has two faces).
/// Throws InvalidInputError for a mesh without faces, bad face indices, non-finite vertices, an
/// open or non-manifold mesh, spacing_mm not finite and > 0, or a grid above max_voxels.
Mask mask_from_closed_mesh(const TriangleMesh& mesh, double spacing_mm, const MeshMaskOptions& options = {});

}  // namespace gwsim::geometry
