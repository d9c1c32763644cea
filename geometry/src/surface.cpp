// surface_from_mask: mask preparation (components, crop, padding, Gaussian smoothing), the
// CGAL meshing steps (surface_cgal.cpp), open-end cuts and the map to the world frame.

#include "gwsim/geometry/surface.h"

#include "geometry_internal.h"

#include <gwsim/core/error.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numeric>

namespace gwsim::geometry {
namespace {

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

void validate(const Mask& mask, const SurfaceOptions& o) {
  if (mask.dims[0] <= 0 || mask.dims[1] <= 0 || mask.dims[2] <= 0)
    throw InvalidInputError("mask", "empty grid (a dimension is zero or negative)");
  if (mask.voxels.size() != mask.voxel_count())
    throw InvalidInputError("mask", "voxel storage does not match dims");
  for (int a = 0; a < 3; ++a)
    if (!(mask.spacing_mm[a] > 0.0) || !std::isfinite(mask.spacing_mm[a]))
      throw InvalidInputError("mask.spacing_mm", "spacing must be finite and positive");
  if (!mask.origin_mm.allFinite()) throw InvalidInputError("mask.origin_mm", "origin must be finite");
  const double det = mask.direction.determinant();
  if (!mask.direction.allFinite() || !(std::abs(det) > 1e-6))
    throw InvalidInputError("mask.direction", "direction matrix must be finite and invertible");
  auto positive = [](double x) { return x > 0.0 && std::isfinite(x); };
  auto non_negative = [](double x) { return x >= 0.0 && std::isfinite(x); };
  if (!non_negative(o.smoothing_sigma_voxels) || o.smoothing_sigma_voxels > 10.0)
    throw InvalidInputError("smoothing_sigma_voxels", "must be in [0, 10]");
  if (!(o.iso_value > 0.0 && o.iso_value < 1.0)) throw InvalidInputError("iso_value", "must be in (0, 1)");
  if (!(o.facet_angle_deg > 0.0 && o.facet_angle_deg <= 35.0))
    throw InvalidInputError("facet_angle_deg", "must be in (0, 35] degrees (Mesh_3 terminates up to 30)");
  if (!non_negative(o.facet_size_mm)) throw InvalidInputError("facet_size_mm", "must be >= 0");
  if (!non_negative(o.facet_distance_mm)) throw InvalidInputError("facet_distance_mm", "must be >= 0");
  if (!non_negative(o.target_edge_mm)) throw InvalidInputError("target_edge_mm", "must be >= 0");
  if (o.remesh_iterations < 0 || o.remesh_iterations > 100)
    throw InvalidInputError("remesh_iterations", "must be in [0, 100]");
  if (o.relaxation_steps < 0 || o.relaxation_steps > 100)
    throw InvalidInputError("relaxation_steps", "must be in [0, 100]");
  (void)positive;
}

// 26-connected components of the set voxels; returns a label per voxel (-1 unset) and sizes.
std::vector<int> label_components(const Mask& mask, std::vector<std::size_t>& sizes) {
  const auto n = mask.voxel_count();
  std::vector<int> label(n, -1);
  std::vector<std::size_t> stack;
  const std::int64_t nx = mask.dims[0], ny = mask.dims[1], nz = mask.dims[2];
  for (std::size_t start = 0; start < n; ++start) {
    if (!mask.voxels[start] || label[start] >= 0) continue;
    const int id = static_cast<int>(sizes.size());
    sizes.push_back(0);
    label[start] = id;
    stack.push_back(start);
    while (!stack.empty()) {
      const std::size_t cur = stack.back();
      stack.pop_back();
      ++sizes[id];
      const std::int64_t i = std::int64_t(cur % nx), j = std::int64_t((cur / nx) % ny), k = std::int64_t(cur / (nx * ny));
      for (std::int64_t dk = -1; dk <= 1; ++dk)
        for (std::int64_t dj = -1; dj <= 1; ++dj)
          for (std::int64_t di = -1; di <= 1; ++di) {
            const std::int64_t a = i + di, b = j + dj, c = k + dk;
            if (a < 0 || b < 0 || c < 0 || a >= nx || b >= ny || c >= nz) continue;
            const std::size_t q = mask.linear_index(a, b, c);
            if (mask.voxels[q] && label[q] < 0) {
              label[q] = id;
              stack.push_back(q);
            }
          }
    }
  }
  return label;
}

// Separable Gaussian along one axis, replicating the border value.
void gaussian_axis(std::vector<float>& v, const std::array<int, 3>& dims, int axis, double sigma) {
  if (sigma <= 0.0) return;
  const int radius = static_cast<int>(std::ceil(3.0 * sigma));
  std::vector<double> w(2 * radius + 1);
  for (int t = -radius; t <= radius; ++t) w[t + radius] = std::exp(-0.5 * t * t / (sigma * sigma));
  const double sum = std::accumulate(w.begin(), w.end(), 0.0);
  for (auto& x : w) x /= sum;
  const std::size_t stride[3] = {1, std::size_t(dims[0]), std::size_t(dims[0]) * std::size_t(dims[1])};
  const int len = dims[axis];
  const int o1 = (axis + 1) % 3, o2 = (axis + 2) % 3;
  std::vector<float> line(len), outl(len);
  for (int b = 0; b < dims[o2]; ++b)
    for (int a = 0; a < dims[o1]; ++a) {
      const std::size_t base = std::size_t(a) * stride[o1] + std::size_t(b) * stride[o2];
      for (int t = 0; t < len; ++t) line[t] = v[base + std::size_t(t) * stride[axis]];
      for (int t = 0; t < len; ++t) {
        double acc = 0.0;
        for (int q = -radius; q <= radius; ++q) acc += w[q + radius] * line[std::clamp(t + q, 0, len - 1)];
        outl[t] = static_cast<float>(acc);
      }
      for (int t = 0; t < len; ++t) v[base + std::size_t(t) * stride[axis]] = outl[t];
    }
}

}  // namespace

TriangleMesh surface_from_mask(const Mask& mask, const SurfaceOptions& options, SurfaceReport* report) {
  const auto t_start = Clock::now();
  validate(mask, options);
  SurfaceReport rep;

  std::vector<std::size_t> sizes;
  const auto label = label_components(mask, sizes);
  if (sizes.empty()) throw InvalidInputError("mask", "no voxel is set: nothing to mesh");
  rep.mask_components = sizes.size();
  const int keep_label = static_cast<int>(std::max_element(sizes.begin(), sizes.end()) - sizes.begin());
  auto kept = [&](std::size_t q) { return label[q] >= 0 && (options.keep_all_components || label[q] == keep_label); };

  // Crop to the kept voxels and pad: room for the Gaussian, for a closed cap beyond the
  // border, and (open ends) for a straight continuation of the vessel past the cut plane.
  std::array<std::int64_t, 3> lo{mask.dims[0], mask.dims[1], mask.dims[2]}, hi{-1, -1, -1};
  for (std::int64_t k = 0; k < mask.dims[2]; ++k)
    for (std::int64_t j = 0; j < mask.dims[1]; ++j)
      for (std::int64_t i = 0; i < mask.dims[0]; ++i)
        if (kept(mask.linear_index(i, j, k))) {
          const std::int64_t idx[3] = {i, j, k};
          for (int a = 0; a < 3; ++a) {
            lo[a] = std::min(lo[a], idx[a]);
            hi[a] = std::max(hi[a], idx[a]);
          }
        }
  const double sigma = options.smoothing_sigma_voxels;
  const int pad = static_cast<int>(std::ceil(3.0 * sigma)) + (options.open_ends ? 4 : 2);
  detail::FloatGrid grid;
  std::array<std::int64_t, 3> offset{};
  for (int a = 0; a < 3; ++a) {
    offset[a] = lo[a] - pad;
    grid.dims[a] = static_cast<int>(hi[a] - lo[a] + 1 + 2 * pad);
    grid.spacing_mm[a] = mask.spacing_mm[a];
  }
  const std::size_t n = std::size_t(grid.dims[0]) * std::size_t(grid.dims[1]) * std::size_t(grid.dims[2]);
  grid.values.assign(n, 0.0f);
  auto gidx = [&](int a, int b, int c) {
    return std::size_t(a) + std::size_t(grid.dims[0]) * (std::size_t(b) + std::size_t(grid.dims[1]) * std::size_t(c));
  };
  for (int c = 0; c < grid.dims[2]; ++c)
    for (int b = 0; b < grid.dims[1]; ++b)
      for (int a = 0; a < grid.dims[0]; ++a) {
        std::int64_t i = offset[0] + a, j = offset[1] + b, k = offset[2] + c;
        if (options.open_ends) {  // replicate the border slices outwards
          i = std::clamp<std::int64_t>(i, 0, mask.dims[0] - 1);
          j = std::clamp<std::int64_t>(j, 0, mask.dims[1] - 1);
          k = std::clamp<std::int64_t>(k, 0, mask.dims[2] - 1);
        } else if (!mask.contains(i, j, k)) {
          continue;
        }
        if (kept(mask.linear_index(i, j, k))) grid.values[gidx(a, b, c)] = 1.0f;
      }
  for (int a = 0; a < 3; ++a) gaussian_axis(grid.values, grid.dims, a, sigma);
  // The outermost layer is outside: the iso-surface closes inside the padded box.
  for (int c = 0; c < grid.dims[2]; ++c)
    for (int b = 0; b < grid.dims[1]; ++b)
      for (int a = 0; a < grid.dims[0]; ++a)
        if (a == 0 || b == 0 || c == 0 || a == grid.dims[0] - 1 || b == grid.dims[1] - 1 || c == grid.dims[2] - 1)
          grid.values[gidx(a, b, c)] = 0.0f;

  // Seeds: iso crossings on grid edges, thinned to about one per facet-size cell.
  const double min_spacing = mask.spacing_mm.minCoeff();
  double edge_mm = options.target_edge_mm;
  const double facet_size =
      options.facet_size_mm > 0 ? options.facet_size_mm : (edge_mm > 0 ? 0.75 * edge_mm : min_spacing);
  // The approximation distance follows the facet size as well as the voxels: on fine grids a
  // tenth of a voxel chases sub-voxel ripples of the smoothed mask with far more facets than the
  // remeshing keeps (a 512x512x400 grid at 0.24 mm took minutes).
  const double facet_distance =
      options.facet_distance_mm > 0 ? options.facet_distance_mm : std::max(0.1 * min_spacing, facet_size / 15.0);
  std::vector<detail::IsoSeed> seeds;
  {
    const double cell = 2.0 * facet_size;
    std::vector<std::int64_t> taken;
    const Eigen::Vector3d extent = grid.spacing_mm.cwiseProduct(
        Eigen::Vector3d(grid.dims[0], grid.dims[1], grid.dims[2]));
    const std::array<std::int64_t, 3> cells{std::int64_t(extent.x() / cell) + 1, std::int64_t(extent.y() / cell) + 1,
                                            std::int64_t(extent.z() / cell) + 1};
    std::vector<char> used(std::size_t(cells[0] * cells[1] * cells[2]), 0);
    const float iso = static_cast<float>(options.iso_value);
    for (int c = 0; c + 1 < grid.dims[2]; ++c)
      for (int b = 0; b + 1 < grid.dims[1]; ++b)
        for (int a = 0; a + 1 < grid.dims[0]; ++a) {
          const float v0 = grid.values[gidx(a, b, c)];
          const int nb[3][3] = {{a + 1, b, c}, {a, b + 1, c}, {a, b, c + 1}};
          for (const auto& q : nb) {
            const float v1 = grid.values[gidx(q[0], q[1], q[2])];
            if ((v0 > iso) == (v1 > iso)) continue;
            const Eigen::Vector3d p0 = grid.spacing_mm.cwiseProduct(Eigen::Vector3d(a, b, c));
            const Eigen::Vector3d p1 = grid.spacing_mm.cwiseProduct(Eigen::Vector3d(q[0], q[1], q[2]));
            const Eigen::Vector3d mid = 0.5 * (p0 + p1);
            const std::size_t cid = std::size_t(std::int64_t(mid.x() / cell)) +
                                    std::size_t(cells[0]) * (std::size_t(std::int64_t(mid.y() / cell)) +
                                                             std::size_t(cells[1]) * std::size_t(std::int64_t(mid.z() / cell)));
            if (used[cid]) continue;
            used[cid] = 1;
            seeds.push_back(v0 > iso ? detail::IsoSeed{p0, p1} : detail::IsoSeed{p1, p0});
          }
        }
  }
  rep.seconds_preprocess = seconds_since(t_start);
  if (seeds.empty())
    throw InvalidInputError("mask", "the smoothed mask never reaches the iso-value (structure thinner than the smoothing)");

  auto t0 = Clock::now();
  detail::Mesh3Params mp;
  mp.iso_value = options.iso_value;
  mp.facet_angle_deg = options.facet_angle_deg;
  mp.facet_size_mm = facet_size;
  mp.facet_distance_mm = facet_distance;
  mp.max_vertices = options.max_mesh_vertices;
  mp.seed = options.random_seed;
  TriangleMesh mesh = detail::mesh_iso_surface(grid, seeds, mp);
  rep.seconds_mesh3 = seconds_since(t0);
  if (mesh.faces.empty()) throw InvalidInputError("mask", "surface meshing produced no triangle");
  if (!options.keep_all_components) mesh = detail::largest_component(mesh);

  t0 = Clock::now();
  if (options.target_triangles > 0) {
    // Equilateral triangles of edge e have area sqrt(3)/4 e^2.
    edge_mm = std::sqrt(4.0 * surface_area(mesh) / (std::sqrt(3.0) * double(options.target_triangles)));
  }
  if (edge_mm > 0 && options.remesh_iterations > 0) {
    mesh = detail::remesh_isotropic(mesh, edge_mm, options.remesh_iterations, options.relaxation_steps);
    rep.edge_length_mm = edge_mm;
  }
  rep.seconds_remesh = seconds_since(t0);

  if (options.open_ends) {
    // Cut at the boundary voxel centres (local frame: index offset times spacing).
    const double snap = 0.2 * (edge_mm > 0 ? edge_mm : facet_size);
    for (int a = 0; a < 3; ++a) {
      Eigen::Vector3d nrm = Eigen::Vector3d::Zero();
      nrm[a] = 1.0;
      const double low_plane = (0 - offset[a]) * grid.spacing_mm[a];
      const double high_plane = (mask.dims[a] - 1 - offset[a]) * grid.spacing_mm[a];
      mesh = detail::clip_by_plane(mesh, nrm, low_plane, snap);
      mesh = detail::clip_by_plane(mesh, -nrm, -high_plane, snap);
    }
    if (!options.keep_all_components) mesh = detail::largest_component(mesh);
    if (mesh.faces.empty()) throw InvalidInputError("mask", "nothing left after cutting the open ends");
  }

  // Local frame -> world: p_world = origin + D * (p_local + spacing .* offset).
  const Eigen::Vector3d shift = mask.spacing_mm.cwiseProduct(Eigen::Vector3d(double(offset[0]), double(offset[1]), double(offset[2])));
  for (auto& p : mesh.vertices) p = mask.origin_mm + mask.direction * (p + shift);
  if (mask.direction.determinant() < 0)
    for (auto& f : mesh.faces) std::swap(f[1], f[2]);

  const MeshTopology topo = analyze_topology(mesh);
  rep.triangles = mesh.faces.size();
  rep.vertices = mesh.vertices.size();
  rep.components = topo.components;
  rep.euler_characteristic = topo.euler_characteristic;
  rep.boundary_loops = topo.boundary_loops;
  rep.genus = topo.components == 1 ? (2 - topo.euler_characteristic - long(topo.boundary_loops)) / 2 : 0;
  rep.watertight = topo.watertight();
  rep.manifold = topo.non_manifold_edges == 0;
  rep.consistently_oriented = topo.consistently_oriented();
  rep.area_mm2 = surface_area(mesh);
  rep.volume_mm3 = enclosed_volume(mesh);
  rep.seconds_total = seconds_since(t_start);
  if (report) *report = rep;
  return mesh;
}

double edge_for_spacing_mm(const Eigen::Vector3d& spacing_mm) {
  return std::max(0.8, 1.2 * std::cbrt(spacing_mm.prod()));
}

}  // namespace gwsim::geometry
