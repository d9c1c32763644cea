#include "gwsim/segmentation/phantom.h"

#include <gwsim/core/error.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <thread>
#include <vector>

namespace gwsim::segmentation {
namespace {

constexpr double kPi = 3.14159265358979323846;

// One capsule-like piece of a tube: the axis segment a..a+ab with radii ra..ra+dr, and the
// axis-aligned box of its swept spheres.
struct Piece {
  Eigen::Vector3d a, ab;
  double ra = 0, dr = 0, inv_len2 = 0, r_max = 0;
  Eigen::Vector3d lo, hi;

  double distance(const Eigen::Vector3d& p) const {
    const Eigen::Vector3d ap = p - a;
    const double t = std::clamp(ap.dot(ab) * inv_len2, 0.0, 1.0);
    return (ap - t * ab).norm() - (ra + t * dr);
  }
};

void validate(const TubeModel& model, const char* field = "model") {
  for (std::size_t b = 0; b < model.branches.size(); ++b) {
    const auto& br = model.branches[b];
    const std::string where = std::string(field) + ".branches[" + std::to_string(b) + "]";
    if (br.axis_mm.empty()) throw InvalidInputError(where, "axis has no points");
    if (br.radius_mm.size() != br.axis_mm.size())
      throw InvalidInputError(where, "radius_mm and axis_mm differ in size");
    for (std::size_t i = 0; i < br.axis_mm.size(); ++i) {
      if (!br.axis_mm[i].allFinite()) throw InvalidInputError(where, "axis point is not finite");
      if (!(br.radius_mm[i] > 0.0) || !std::isfinite(br.radius_mm[i]))
        throw InvalidInputError(where, "radius must be positive and finite");
    }
  }
}

std::vector<Piece> pieces_of(const TubeModel& model) {
  validate(model);
  std::vector<Piece> out;
  for (const auto& br : model.branches) {
    const std::size_t n = br.axis_mm.size();
    for (std::size_t i = 0; i + 1 < std::max<std::size_t>(n, 2); ++i) {
      const std::size_t j = std::min(i + 1, n - 1);  // single-point branch: a sphere
      Piece pc;
      pc.a = br.axis_mm[i];
      pc.ab = br.axis_mm[j] - br.axis_mm[i];
      pc.ra = br.radius_mm[i];
      pc.dr = br.radius_mm[j] - br.radius_mm[i];
      const double len2 = pc.ab.squaredNorm();
      pc.inv_len2 = len2 > 0.0 ? 1.0 / len2 : 0.0;
      pc.r_max = std::max(br.radius_mm[i], br.radius_mm[j]);
      pc.lo = pc.a.cwiseMin(br.axis_mm[j]).array() - pc.r_max;
      pc.hi = pc.a.cwiseMax(br.axis_mm[j]).array() + pc.r_max;
      out.push_back(pc);
    }
  }
  return out;
}

double box_distance(const Eigen::Vector3d& p, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) {
  const Eigen::Vector3d d = (lo - p).cwiseMax(p - hi).cwiseMax(0.0);
  return d.norm();
}

// Runs fn(k_begin, k_end) over slabs of slices on a few threads.
template <class Fn>
void parallel_slices(std::int64_t nk, Fn&& fn) {
  const unsigned hw = std::max(1u, std::thread::hardware_concurrency());
  const std::int64_t threads = std::clamp<std::int64_t>(static_cast<std::int64_t>(hw), 1, std::max<std::int64_t>(nk, 1));
  if (threads <= 1) {
    fn(std::int64_t{0}, nk);
    return;
  }
  std::vector<std::thread> pool;
  const std::int64_t chunk = (nk + threads - 1) / threads;
  for (std::int64_t t = 0; t < threads; ++t) {
    const std::int64_t k0 = t * chunk, k1 = std::min(nk, k0 + chunk);
    if (k0 >= k1) break;
    pool.emplace_back([&fn, k0, k1] { fn(k0, k1); });
  }
  for (auto& th : pool) th.join();
}

template <class T>
void check_grid(const Volume<T>& grid, const char* field) {
  if (grid.dims[0] <= 0 || grid.dims[1] <= 0 || grid.dims[2] <= 0)
    throw InvalidInputError(field, "grid has no voxels");
  if (!grid.spacing_mm.allFinite() || (grid.spacing_mm.array() <= 0.0).any())
    throw InvalidInputError(field, "spacing must be positive and finite");
  if (std::abs(grid.direction.determinant()) < 1e-12) throw InvalidInputError(field, "direction is singular");
}

// Index range [lo, hi] (inclusive, clipped to the grid) of voxels whose centres may lie in the
// world box lo_mm..hi_mm.
template <class T>
bool index_range(const Volume<T>& grid, const Eigen::Vector3d& lo_mm, const Eigen::Vector3d& hi_mm,
                 std::int64_t lo[3], std::int64_t hi[3]) {
  Eigen::Vector3d cmin = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector3d cmax = -cmin;
  for (int c = 0; c < 8; ++c) {
    const Eigen::Vector3d corner((c & 1) ? hi_mm.x() : lo_mm.x(), (c & 2) ? hi_mm.y() : lo_mm.y(),
                                 (c & 4) ? hi_mm.z() : lo_mm.z());
    const Eigen::Vector3d ijk = grid.world_to_index(corner);
    cmin = cmin.cwiseMin(ijk);
    cmax = cmax.cwiseMax(ijk);
  }
  for (int a = 0; a < 3; ++a) {
    lo[a] = std::max<std::int64_t>(0, static_cast<std::int64_t>(std::ceil(cmin[a] - 1e-9)));
    hi[a] = std::min<std::int64_t>(grid.dims[a] - 1, static_cast<std::int64_t>(std::floor(cmax[a] + 1e-9)));
    if (lo[a] > hi[a]) return false;
  }
  return true;
}

// Visits every (piece, voxel) pair with the voxel centre in the piece's box grown by `grow_mm`,
// slab-parallel over k: visit(linear_index, world_point, piece). Each thread owns its slices.
template <class T, class Visit>
void splat(const std::vector<Piece>& pieces, const Volume<T>& grid, double grow_mm, Visit&& visit) {
  const Eigen::Matrix3d m = grid.index_to_world_linear();
  parallel_slices(grid.dims[2], [&](std::int64_t k0, std::int64_t k1) {
    for (const Piece& pc : pieces) {
      std::int64_t lo[3], hi[3];
      if (!index_range(grid, pc.lo.array() - grow_mm, pc.hi.array() + grow_mm, lo, hi)) continue;
      const std::int64_t ka = std::max(lo[2], k0), kb = std::min(hi[2], k1 - 1);
      for (std::int64_t k = ka; k <= kb; ++k)
        for (std::int64_t j = lo[1]; j <= hi[1]; ++j) {
          const Eigen::Vector3d row = grid.origin_mm + m.col(1) * static_cast<double>(j) + m.col(2) * static_cast<double>(k);
          const std::size_t base = grid.linear_index(0, j, k);
          for (std::int64_t i = lo[0]; i <= hi[0]; ++i)
            visit(base + static_cast<std::size_t>(i), Eigen::Vector3d(row + m.col(0) * static_cast<double>(i)), pc);
        }
    }
  });
}

// std::mt19937_64 + our own Box–Muller, so the noise is identical on every platform
// (std::normal_distribution is implementation-defined).
class GaussianNoise {
 public:
  explicit GaussianNoise(std::uint64_t seed) : gen_(seed) {}
  double next() {
    if (has_spare_) {
      has_spare_ = false;
      return spare_;
    }
    const double u1 = (static_cast<double>(gen_() >> 11) + 0.5) * (1.0 / 9007199254740992.0);
    const double u2 = static_cast<double>(gen_() >> 11) * (1.0 / 9007199254740992.0);
    const double r = std::sqrt(-2.0 * std::log(u1));
    spare_ = r * std::sin(2.0 * kPi * u2);
    has_spare_ = true;
    return r * std::cos(2.0 * kPi * u2);
  }

 private:
  std::mt19937_64 gen_;
  double spare_ = 0.0;
  bool has_spare_ = false;
};

std::uint64_t splitmix64(std::uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

Volume<float> make_grid(const Eigen::Vector3d& lo, const Index3& dims, const Eigen::Vector3d& spacing) {
  Volume<float> g;
  g.dims = dims;
  g.spacing_mm = spacing;
  g.origin_mm = lo;
  g.direction = Eigen::Matrix3d::Identity();
  g.voxels.assign(g.voxel_count(), 0.0f);
  return g;
}

// A branch sampled from a parametric curve u in [0,1].
template <class Curve, class Radius>
TubeBranch sample_branch(const std::string& name, int samples, Curve&& curve, Radius&& radius) {
  TubeBranch b;
  b.name = name;
  for (int s = 0; s < samples; ++s) {
    const double u = static_cast<double>(s) / (samples - 1);
    b.axis_mm.push_back(curve(u));
    b.radius_mm.push_back(radius(u));
  }
  return b;
}

void require_samples(int samples) {
  if (samples < 2) throw InvalidInputError("samples", "need at least 2 axis samples");
}
void require_positive(double v, const char* field) {
  if (!(v > 0.0) || !std::isfinite(v)) throw InvalidInputError(field, "must be positive and finite");
}

}  // namespace

double TubeModel::signed_distance(const Eigen::Vector3d& p_mm) const {
  // No allocation per query: callers probe points one by one in loops.
  double best = std::numeric_limits<double>::infinity();
  for (const auto& br : branches) {
    const std::size_t n = std::min(br.axis_mm.size(), br.radius_mm.size());
    if (n == 1) best = std::min(best, (p_mm - br.axis_mm[0]).norm() - br.radius_mm[0]);
    for (std::size_t i = 0; i + 1 < n; ++i) {
      const Eigen::Vector3d& a = br.axis_mm[i];
      const Eigen::Vector3d& b = br.axis_mm[i + 1];
      const double ra = br.radius_mm[i], rb = br.radius_mm[i + 1];
      // Distance to the axis segment's box minus the larger radius bounds it from below.
      const Eigen::Vector3d lo = a.cwiseMin(b), hi = a.cwiseMax(b);
      if (box_distance(p_mm, lo, hi) - std::max(ra, rb) >= best) continue;
      const Eigen::Vector3d ab = b - a, ap = p_mm - a;
      const double len2 = ab.squaredNorm();
      const double t = len2 > 0.0 ? std::clamp(ap.dot(ab) / len2, 0.0, 1.0) : 0.0;
      best = std::min(best, (ap - t * ab).norm() - (ra + t * (rb - ra)));
    }
  }
  return best;
}

Centerline TubeModel::centerline() const {
  validate(*this);
  Centerline cl;
  constexpr double kMergeMm = 1e-6;
  for (const auto& br : branches) {
    CenterlineBranch out;
    out.name = br.name;
    for (std::size_t i = 0; i < br.axis_mm.size(); ++i) {
      int id = -1;
      for (std::size_t n = 0; n < cl.nodes.size(); ++n)
        if ((cl.nodes[n].position_mm - br.axis_mm[i]).norm() < kMergeMm) {
          id = static_cast<int>(n);
          break;
        }
      if (id < 0) {
        id = static_cast<int>(cl.nodes.size());
        cl.nodes.push_back({br.axis_mm[i], br.radius_mm[i]});
      }
      if (out.nodes.empty() || out.nodes.back() != id) out.nodes.push_back(id);
    }
    if (out.nodes.size() >= 2) cl.branches.push_back(std::move(out));
  }
  return cl;
}

void TubeModel::bounds(Eigen::Vector3d& min_mm, Eigen::Vector3d& max_mm) const {
  validate(*this);
  min_mm = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  max_mm = -min_mm;
  for (const auto& br : branches)
    for (std::size_t i = 0; i < br.axis_mm.size(); ++i) {
      min_mm = min_mm.cwiseMin(br.axis_mm[i] - Eigen::Vector3d::Constant(br.radius_mm[i]));
      max_mm = max_mm.cwiseMax(br.axis_mm[i] + Eigen::Vector3d::Constant(br.radius_mm[i]));
    }
  if (branches.empty()) min_mm = max_mm = Eigen::Vector3d::Zero();
}

TubeModel straight_tube(double length_mm, double radius_mm, const Eigen::Vector3d& start_mm, int samples) {
  require_positive(length_mm, "length_mm");
  require_positive(radius_mm, "radius_mm");
  require_samples(samples);
  TubeModel m;
  m.branches.push_back(sample_branch(
      "tube", samples, [&](double u) { return Eigen::Vector3d(start_mm + Eigen::Vector3d(0, 0, u * length_mm)); },
      [&](double) { return radius_mm; }));
  return m;
}

TubeModel torus_tube(double bend_radius_mm, double radius_mm, double arc_rad, int samples) {
  require_positive(bend_radius_mm, "bend_radius_mm");
  require_positive(radius_mm, "radius_mm");
  require_positive(arc_rad, "arc_rad");
  require_samples(samples);
  TubeModel m;
  m.branches.push_back(sample_branch(
      "torus", samples,
      [&](double u) {
        return Eigen::Vector3d(bend_radius_mm * std::cos(u * arc_rad), bend_radius_mm * std::sin(u * arc_rad), 0.0);
      },
      [&](double) { return radius_mm; }));
  return m;
}

TubeModel y_bifurcation(double trunk_length_mm, double branch_length_mm, double half_angle_rad,
                        double trunk_radius_mm, double branch_radius_mm, int samples) {
  require_positive(trunk_length_mm, "trunk_length_mm");
  require_positive(branch_length_mm, "branch_length_mm");
  require_positive(half_angle_rad, "half_angle_rad");
  require_positive(trunk_radius_mm, "trunk_radius_mm");
  require_positive(branch_radius_mm, "branch_radius_mm");
  require_samples(samples);
  TubeModel m;
  const Eigen::Vector3d fork(0, 0, trunk_length_mm);
  m.branches.push_back(sample_branch(
      "trunk", samples, [&](double u) { return Eigen::Vector3d(0, 0, u * trunk_length_mm); },
      [&](double) { return trunk_radius_mm; }));
  for (int side : {-1, 1}) {
    const Eigen::Vector3d dir(side * std::sin(half_angle_rad), 0.0, std::cos(half_angle_rad));
    m.branches.push_back(sample_branch(
        side < 0 ? "left" : "right", samples,
        [&](double u) { return Eigen::Vector3d(fork + dir * (u * branch_length_mm)); },
        [&](double) { return branch_radius_mm; }));
  }
  return m;
}

TubeModel paper_phantom() {
  // Trunk: an S-curve along x with a 50% (diameter) stenosis at 45% of its length.
  // Main branch: wide, curving away in +y (and a little -z). Side branch: narrow, leaving
  // towards -y and +z. All three share the fork point (55, 10, 0).
  TubeModel m;
  const double trunk_r = 4.0;
  m.branches.push_back(sample_branch(
      "trunk", 121,
      [](double s) {
        return Eigen::Vector3d(55.0 * s, 10.0 * 0.5 * (1.0 - std::cos(kPi * s)), 3.0 * std::sin(kPi * s));
      },
      [&](double s) {
        const double w = (s - 0.45) / 0.1;
        if (std::abs(w) >= 1.0) return trunk_r;
        return trunk_r * (1.0 - 0.5 * 0.5 * (1.0 + std::cos(kPi * w)));  // 2 mm at the throat
      }));
  m.branches.push_back(sample_branch(
      "main", 121, [](double u) { return Eigen::Vector3d(55.0 + 60.0 * u, 10.0 + 30.0 * u * u, -8.0 * u * u); },
      [](double u) { return 3.5 - 0.5 * u; }));
  m.branches.push_back(sample_branch(
      "side", 81, [](double u) { return Eigen::Vector3d(55.0 + 35.0 * u, 10.0 - 20.0 * u, 24.0 * u - 6.0 * u * u); },
      [](double u) { return 2.0 - 0.5 * u; }));
  return m;
}

Volume<float> grid_for(const TubeModel& model, double spacing_mm, double margin_mm) {
  require_positive(spacing_mm, "spacing_mm");
  if (!(margin_mm >= 0.0) || !std::isfinite(margin_mm)) throw InvalidInputError("margin_mm", "must be >= 0");
  Eigen::Vector3d lo, hi;
  model.bounds(lo, hi);
  lo.array() -= margin_mm;
  hi.array() += margin_mm;
  Index3 dims{};
  double total = 1.0;
  for (int a = 0; a < 3; ++a) {
    const double n = std::ceil((hi[a] - lo[a]) / spacing_mm) + 1.0;
    if (n > double(1 << 20)) throw InvalidInputError("spacing_mm", "grid too large for this model");
    dims[a] = static_cast<std::int64_t>(n);
    total *= n;
  }
  if (total > double(std::uint64_t{1} << 31)) throw InvalidInputError("spacing_mm", "grid over 2^31 voxels");
  return make_grid(lo, dims, Eigen::Vector3d::Constant(spacing_mm));
}

Volume<float> grid_with_dims(const TubeModel& model, const Index3& dims, double margin_mm) {
  double total = 1.0;
  for (int a = 0; a < 3; ++a) {
    if (dims[a] < 2 || dims[a] > (1 << 16)) throw InvalidInputError("dims", "each dimension must be in 2..65536");
    total *= static_cast<double>(dims[a]);
  }
  if (total > double(std::uint64_t{1} << 31)) throw InvalidInputError("dims", "grid over 2^31 voxels");
  if (!(margin_mm >= 0.0) || !std::isfinite(margin_mm)) throw InvalidInputError("margin_mm", "must be >= 0");
  Eigen::Vector3d lo, hi;
  model.bounds(lo, hi);
  lo.array() -= margin_mm;
  hi.array() += margin_mm;
  Eigen::Vector3d spacing;
  for (int a = 0; a < 3; ++a) spacing[a] = std::max(hi[a] - lo[a], 1e-6) / static_cast<double>(dims[a] - 1);
  return make_grid(lo, dims, spacing);
}

template <class T>
Volume<float> signed_distance_volume(const TubeModel& model, const Volume<T>& grid, double band_mm) {
  check_grid(grid, "grid");
  require_positive(band_mm, "band_mm");
  const std::vector<Piece> pieces = pieces_of(model);
  Volume<float> out = grid.template same_grid<float>(static_cast<float>(band_mm));
  float* dst = out.voxels.data();
  splat(pieces, grid, band_mm, [&](std::size_t idx, const Eigen::Vector3d& p, const Piece& pc) {
    const float d = static_cast<float>(pc.distance(p));
    if (d < dst[idx]) dst[idx] = d;
  });
  return out;
}

template <class T>
Mask rasterize(const TubeModel& model, const Volume<T>& grid) {
  check_grid(grid, "grid");
  const std::vector<Piece> pieces = pieces_of(model);
  Mask out = grid.template same_grid<std::uint8_t>(0);
  std::uint8_t* dst = out.voxels.data();
  splat(pieces, grid, 0.0, [&](std::size_t idx, const Eigen::Vector3d& p, const Piece& pc) {
    if (!dst[idx] && pc.distance(p) < 0.0) dst[idx] = 1;
  });
  return out;
}

template <class T>
Mask bone_mask(const TubeModel& model, const Volume<T>& grid, const CtPhantomOptions& options) {
  check_grid(grid, "grid");
  if (!(options.bone_clearance_mm >= 0.0)) throw InvalidInputError("bone_clearance_mm", "must be >= 0");
  const Volume<float> sdf = signed_distance_volume(model, grid, std::max(options.bone_clearance_mm, 0.5) + 0.1);
  Mask out = grid.template same_grid<std::uint8_t>(0);
  auto range = [&](int axis, double from, double to, std::int64_t& lo, std::int64_t& hi) {
    lo = static_cast<std::int64_t>(std::floor(from * static_cast<double>(grid.dims[axis])));
    hi = static_cast<std::int64_t>(std::ceil(to * static_cast<double>(grid.dims[axis])));
    lo = std::clamp<std::int64_t>(lo, 0, grid.dims[axis]);
    hi = std::clamp<std::int64_t>(hi, 0, grid.dims[axis]);
  };
  std::int64_t i0, i1, j0, j1, k0, k1;
  range(0, 0.0, 0.4, i0, i1);
  range(1, 0.78, 1.0, j0, j1);
  range(2, 0.4, 0.6, k0, k1);
  for (std::int64_t k = k0; k < k1; ++k)
    for (std::int64_t j = j0; j < j1; ++j)
      for (std::int64_t i = i0; i < i1; ++i) {
        const std::size_t idx = grid.linear_index(i, j, k);
        if (sdf.voxels[idx] >= options.bone_clearance_mm) out.voxels[idx] = 1;
      }
  return out;
}

ImageVolume synthesize_ct(const TubeModel& model, const Volume<float>& grid, const CtPhantomOptions& options) {
  check_grid(grid, "grid");
  if (!(options.wall_blur_mm >= 0.0)) throw InvalidInputError("wall_blur_mm", "must be >= 0");
  if (!(options.noise_sigma_hu >= 0.0)) throw InvalidInputError("noise_sigma_hu", "must be >= 0");
  // Beyond 6 sigma the erf profile is flat to 1e-9: no need for the exact distance there.
  const double min_voxel = grid.spacing_mm.minCoeff();
  const double band = std::max(6.0 * options.wall_blur_mm, min_voxel);
  ImageVolume ct = signed_distance_volume(model, grid, band);
  Mask bone;
  if (options.add_bone) bone = bone_mask(model, grid, options);
  const double lumen = options.lumen_hu, tissue = options.tissue_hu;
  const double inv = options.wall_blur_mm > 0.0 ? 1.0 / (std::sqrt(2.0) * options.wall_blur_mm) : 0.0;
  const std::size_t slice = static_cast<std::size_t>(grid.dims[0]) * static_cast<std::size_t>(grid.dims[1]);
  parallel_slices(grid.dims[2], [&](std::int64_t k0, std::int64_t k1) {
    for (std::int64_t k = k0; k < k1; ++k) {
      // One noise stream per slice: deterministic whatever the thread count.
      GaussianNoise noise(splitmix64(options.noise_seed ^ (0x5DEECE66Dull * static_cast<std::uint64_t>(k + 1))));
      for (std::size_t n = static_cast<std::size_t>(k) * slice, e = n + slice; n < e; ++n) {
        const double d = ct.voxels[n];
        double frac;
        if (options.wall_blur_mm > 0.0)
          frac = 0.5 * std::erfc(d * inv);
        else
          frac = d < 0.0 ? 1.0 : 0.0;
        double v = tissue + (lumen - tissue) * frac;
        if (options.add_bone && bone.voxels[n]) v = options.bone_hu;
        if (options.noise_sigma_hu > 0.0) v += options.noise_sigma_hu * noise.next();
        ct.voxels[n] = static_cast<float>(v);
      }
    }
  });
  return ct;
}

Phantom make_phantom(const TubeModel& model, const Volume<float>& grid, const CtPhantomOptions& options) {
  Phantom ph;
  ph.model = model;
  ph.ct = synthesize_ct(model, grid, options);
  ph.truth = rasterize(model, grid);
  ph.centerline = model.centerline();
  return ph;
}

Phantom make_paper_phantom(double spacing_mm, const CtPhantomOptions& options) {
  const TubeModel model = paper_phantom();
  return make_phantom(model, grid_for(model, spacing_mm), options);
}

Phantom make_paper_phantom(const Index3& dims, const CtPhantomOptions& options) {
  const TubeModel model = paper_phantom();
  return make_phantom(model, grid_with_dims(model, dims), options);
}

#define GWSIM_PHANTOM_INSTANTIATE(T)                                                                  \
  template Volume<float> signed_distance_volume<T>(const TubeModel&, const Volume<T>&, double);      \
  template Mask rasterize<T>(const TubeModel&, const Volume<T>&);                                    \
  template Mask bone_mask<T>(const TubeModel&, const Volume<T>&, const CtPhantomOptions&);
GWSIM_PHANTOM_INSTANTIATE(float)
GWSIM_PHANTOM_INSTANTIATE(double)
GWSIM_PHANTOM_INSTANTIATE(std::uint8_t)
GWSIM_PHANTOM_INSTANTIATE(std::int16_t)
GWSIM_PHANTOM_INSTANTIATE(std::uint16_t)
GWSIM_PHANTOM_INSTANTIATE(std::uint32_t)
#undef GWSIM_PHANTOM_INSTANTIATE

}  // namespace gwsim::segmentation
