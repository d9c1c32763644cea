// Closed mesh -> mask by x-row crossing parity (no CGAL: each triangle is scan-converted onto
// the (y, z) grid of row origins, which is exact and linear in the number of crossings).

#include <gwsim/core/error.h>
#include <gwsim/geometry/mesh_mask.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

namespace gwsim::geometry {

Mask mask_from_closed_mesh(const TriangleMesh& mesh, double spacing_mm, const MeshMaskOptions& options) {
  const std::string source = "mask_from_closed_mesh";
  if (!std::isfinite(spacing_mm) || spacing_mm <= 0)
    throw InvalidInputError(source, "spacing_mm must be finite and > 0, got " + std::to_string(spacing_mm));
  if (options.padding_voxels < 0) throw InvalidInputError(source, "padding_voxels must be >= 0");
  if (mesh.faces.empty()) throw InvalidInputError(source, "the mesh has no faces");
  const auto nv = static_cast<std::int64_t>(mesh.vertices.size());
  for (const auto& f : mesh.faces)
    for (const auto v : f)
      if (v < 0 || v >= nv) throw InvalidInputError(source, "face index " + std::to_string(v) + " out of range");
  for (const auto& v : mesh.vertices)
    if (!v.allFinite()) throw InvalidInputError(source, "non-finite vertex coordinate");
  const MeshTopology topo = analyze_topology(mesh);
  if (!topo.watertight())
    throw InvalidInputError(source, "the mesh is not closed (" + std::to_string(topo.boundary_edges) + " boundary, " +
                                        std::to_string(topo.non_manifold_edges) + " non-manifold edges)");

  const Box3 box = bounding_box(mesh);
  Mask m;
  const double pad = options.padding_voxels * spacing_mm;
  // Voxel centres sit half a voxel inside the padded box, so none lies on the mesh's extreme planes.
  m.origin_mm = box.min - Eigen::Vector3d::Constant(pad - 0.5 * spacing_mm);
  m.spacing_mm = Eigen::Vector3d::Constant(spacing_mm);
  double total = 1;
  for (int a = 0; a < 3; ++a) {
    const double n = std::floor((box.max[a] + pad - m.origin_mm[a]) / spacing_mm) + 1;
    total *= n;
    if (!(total <= static_cast<double>(options.max_voxels)))
      throw InvalidInputError(source, "the grid would exceed max_voxels (" + std::to_string(options.max_voxels) +
                                          "); use a larger spacing_mm");
    m.dims[a] = static_cast<std::int64_t>(n);
  }
  m.voxels.assign(m.voxel_count(), 0);

  // Row (j, k) runs along x through y = y0 + j h + dy, z = z0 + k h + dz; the small irrational
  // offsets keep rows off mesh edges and vertices lying on the voxel grid.
  const double h = spacing_mm, dy = 1.3217e-5 * h, dz = 0.7391e-5 * h;
  const Eigen::Vector3d& o = m.origin_mm;
  std::vector<std::pair<std::int64_t, double>> crossings;  // (row, x)
  for (const auto& f : mesh.faces) {
    const Eigen::Vector3d& a = mesh.vertices[f[0]];
    const Eigen::Vector3d& b = mesh.vertices[f[1]];
    const Eigen::Vector3d& c = mesh.vertices[f[2]];
    // Twice the signed area of the triangle projected on (y, z); zero: parallel to the rows.
    const double area = (b.y() - a.y()) * (c.z() - a.z()) - (b.z() - a.z()) * (c.y() - a.y());
    if (area == 0) continue;
    const double ylo = std::min({a.y(), b.y(), c.y()}), yhi = std::max({a.y(), b.y(), c.y()});
    const double zlo = std::min({a.z(), b.z(), c.z()}), zhi = std::max({a.z(), b.z(), c.z()});
    const auto j0 = std::max<std::int64_t>(0, static_cast<std::int64_t>(std::ceil((ylo - o.y() - dy) / h)));
    const auto j1 = std::min<std::int64_t>(m.dims[1] - 1, static_cast<std::int64_t>(std::floor((yhi - o.y() - dy) / h)));
    const auto k0 = std::max<std::int64_t>(0, static_cast<std::int64_t>(std::ceil((zlo - o.z() - dz) / h)));
    const auto k1 = std::min<std::int64_t>(m.dims[2] - 1, static_cast<std::int64_t>(std::floor((zhi - o.z() - dz) / h)));
    for (std::int64_t k = k0; k <= k1; ++k) {
      const double z = o.z() + k * h + dz;
      for (std::int64_t j = j0; j <= j1; ++j) {
        const double y = o.y() + j * h + dy;
        // Barycentric weights of (y, z) in the projected triangle.
        const double wb = ((y - a.y()) * (c.z() - a.z()) - (z - a.z()) * (c.y() - a.y())) / area;
        const double wc = ((b.y() - a.y()) * (z - a.z()) - (b.z() - a.z()) * (y - a.y())) / area;
        const double wa = 1 - wb - wc;
        if (wa < 0 || wb < 0 || wc < 0) continue;
        crossings.emplace_back(j + m.dims[1] * k, wa * a.x() + wb * b.x() + wc * c.x());
      }
    }
  }
  std::sort(crossings.begin(), crossings.end());
  for (std::size_t q = 0; q < crossings.size();) {
    std::size_t e = q;
    while (e < crossings.size() && crossings[e].first == crossings[q].first) ++e;
    const std::int64_t row = crossings[q].first, j = row % m.dims[1], k = row / m.dims[1];
    // A row grazing the surface can, in floating point, see an odd count: its last crossing is
    // then unmatched and ignored rather than filling to the grid's end.
    for (std::size_t p = q; p + 1 < e; p += 2) {
      const auto i0 = std::max<std::int64_t>(0, static_cast<std::int64_t>(std::ceil((crossings[p].second - o.x()) / h)));
      const auto i1 = std::min<std::int64_t>(m.dims[0] - 1,
                                             static_cast<std::int64_t>(std::floor((crossings[p + 1].second - o.x()) / h)));
      for (std::int64_t i = i0; i <= i1; ++i) m.at(i, j, k) = 1;
    }
    q = e;
  }
  return m;
}

}  // namespace gwsim::geometry
