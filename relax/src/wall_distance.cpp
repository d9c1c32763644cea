// WallDistance implementations: callable, triangle mesh (closest point), centerline tube.

#include <gwsim/relax/relax.h>

#include <gwsim/core/error.h>
#include <gwsim/geometry/queries.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <deque>
#include <limits>
#include <memory>
#include <stdexcept>
#include <utility>
#include <vector>

namespace gwsim::relax {

namespace {
// Central differences of the gradient with step h, symmetrised.
Eigen::Matrix3d central_difference_hessian(const WallDistance& wall, const Eigen::Vector3d& p, double h) {
  Eigen::Matrix3d H;
  for (int a = 0; a < 3; ++a) {
    Eigen::Vector3d q = p, gp, gm;
    q(a) += h;
    wall.evaluate(q, &gp);
    q(a) = p(a) - h;
    wall.evaluate(q, &gm);
    H.col(a) = (gp - gm) / (2 * h);
  }
  return 0.5 * (H + H.transpose());
}
}  // namespace

Eigen::Matrix3d WallDistance::hessian(const Eigen::Vector3d& p) const { return central_difference_hessian(*this, p, 1e-4); }

namespace {
// max(d, -depth), the gradient zeroed where clamped (evaluate_near_wall's contract).
double clamp_to_depth(double d, Eigen::Vector3d* gradient, double depth_mm) {
  if (d < -depth_mm) {
    if (gradient) gradient->setZero();
    return -depth_mm;
  }
  return d;
}
}  // namespace

double WallDistance::evaluate_near_wall(const Eigen::Vector3d& p, Eigen::Vector3d* gradient, double depth_mm) const {
  return clamp_to_depth(evaluate(p, gradient), gradient, depth_mm);
}

void WallDistance::gather(const Eigen::Vector3d& centre_mm, double /*radius_mm*/, WallNeighbourhood& hood,
                          const WallNeighbourhood* /*nearby*/) const {
  hood.centre_mm = centre_mm;
  hood.radius_mm = -1;
  hood.items.clear();
  hood.keys_mm.clear();
}

double WallDistance::evaluate_near_wall_in(const WallNeighbourhood& /*hood*/, const Eigen::Vector3d& p,
                                           Eigen::Vector3d* gradient, double depth_mm, int* feature) const {
  if (feature) *feature = -1;
  return evaluate_near_wall(p, gradient, depth_mm);
}

Eigen::Matrix3d WallDistance::hessian_in(const WallNeighbourhood& /*hood*/, const Eigen::Vector3d& p, int /*feature*/) const {
  return hessian(p);
}

namespace {
double checked_slope(double max_slope) {
  if (!(std::isfinite(max_slope) && max_slope >= 1))
    throw InvalidInputError("max_slope", "must be finite and >= 1 (a distance changes by 1 mm per mm)");
  return max_slope;
}
}  // namespace

CallableWallDistance CallableWallDistance::from_value(Value value, double gradient_step_mm, double max_slope) {
  if (!value) throw InvalidInputError("wall distance", "empty callable");
  if (!(std::isfinite(gradient_step_mm) && gradient_step_mm > 0))
    throw InvalidInputError("gradient_step_mm", "must be > 0");
  CallableWallDistance w;
  w.value_ = std::move(value);
  w.step_mm_ = gradient_step_mm;
  w.max_slope_ = checked_slope(max_slope);
  return w;
}

CallableWallDistance CallableWallDistance::from_value_and_gradient(ValueAndGradient function, double max_slope) {
  if (!function) throw InvalidInputError("wall distance", "empty callable");
  CallableWallDistance w;
  w.value_and_gradient_ = std::move(function);
  w.max_slope_ = checked_slope(max_slope);
  return w;
}

double CallableWallDistance::evaluate(const Eigen::Vector3d& p, Eigen::Vector3d* gradient) const {
  if (value_and_gradient_) return value_and_gradient_(p, gradient);
  const double v = value_(p);
  if (gradient) {
    for (int a = 0; a < 3; ++a) {
      Eigen::Vector3d q = p;
      q(a) += step_mm_;
      const double plus = value_(q);
      q(a) = p(a) - step_mm_;
      (*gradient)(a) = (plus - value_(q)) / (2 * step_mm_);
    }
  }
  return v;
}

// Closest-point queries through lazily filled grids of candidate faces. For a cell of centre c
// and half diagonal e whose centre lies D from the surface, the face nearest to any point of the
// cell lies within D + 2e of c (it is within D + e of the point): those faces are the cell's
// candidates, listed by distance from c, and a query at t from c scans them until a face's
// distance less t exceeds the best found (instead of walking the AABB tree, which, for points a
// few millimetres inside a wide lumen, visits the many faces at about the same distance: 20-30 us
// a query on the patient aorta). Two grids: coarse cells of the mean edge, whose lists come from
// a fixed binning of the faces (cells of twice the mean edge), and fine cells an eighth as wide,
// each inside one coarse cell. A query scans about the faces within D + 2e of its cell's centre,
// so a fine cell's list answers with a few (bench_relax vmtk/50: 3.7 -> 1.9 ms). A fine cell is
// listed from its coarse cell's list, which holds all of its candidates (those within D_c + 2 e_c
// of the fine centre lie within D_p + 2 e_p of the coarse one, as |c - c_p| <= e_p - e_c and
// D_c <= D_p + |c - c_p|); until it has been queried a few times its queries take the coarse
// list (answering()). Either list gives the same answer, bit for bit. Coarse cells whose lists
// would be very long (far inside a wide lumen) keep using the tree, and so do their fine cells
// (the tree's rounding is its own), or, for evaluate_near_wall, answer -depth when all their
// points are deeper. The contents of a cell are a pure function of the cell, so answers do not
// depend on the order of the queries.
struct MeshWallDistance::Impl {
  geometry::SurfaceDistance surface;
  std::vector<Eigen::Vector3d> vertices;
  std::vector<std::array<int, 3>> faces;
  std::vector<Eigen::Vector3d> face_normals;  // unit, pointing out of the lumen
  std::vector<double> face_offsets;           // n . a: a face's plane is n . x = offset
  MeshSign sign;
  static constexpr int kMaxCandidates = 2048;
  static constexpr int kSplit = 8;                // fine cells along a coarse cell's edge
  static constexpr int kColdQueries = 8;          // a fine cell's queries before it is listed
  static constexpr double kHessianStep = 0.1;     // of the mean edge (hessian)
  static constexpr double kCurvatureDepth = 3.0;  // mean edges (curvature_depth_mm)
  double h = 1;                                    // mean edge: the coarse cells' width
  double fine = 0.25, inv_fine = 4;                // the fine cells' width
  double fine_half_diagonal = 0.5, coarse_half_diagonal = 0.5;
  // With a copy of its face's plane: a query reads its cell's list in order, not the faces at random.
  struct Candidate {
    Eigen::Vector3d normal;  // face_normals[face]
    double offset;           // face_offsets[face]
    float key;               // distance from the cell centre, rounded down
    int face;
  };
  struct Cell {
    Eigen::Vector3d centre{0, 0, 0};
    double centre_distance = 0;  // unsigned distance of the centre to the surface
    bool centre_inside = false;
    bool indexable = true;      // within the 21-bit key range
    int queries = 0;            // a fine cell's queries answered from its coarse cell's list
    const Candidate* list = nullptr;  // its candidates, in a chunk of `candidates`
    int count = -1;                   // how many; -1: not listed yet, -2: too many (use the tree)
    Cell* coarse = nullptr;     // a fine cell's coarse cell (CellMap keeps cells in place)
  };
  // Cells by key: open addressing (linear probing, a power-of-two table at most half full) over
  // a deque that keeps each cell where it was made. A query looks its cell up every time, and
  // std::unordered_map's division and node walk cost more than its scan of a fine cell's list.
  class CellMap {
   public:
    Cell* find(std::uint64_t key) const {
      if (slots_.empty()) return nullptr;
      for (std::size_t i = slot_of(key);; i = (i + 1) & (slots_.size() - 1)) {
        if (slots_[i].key == key + 1) return slots_[i].cell;
        if (slots_[i].key == 0) return nullptr;
      }
    }
    Cell& insert(std::uint64_t key, const Cell& cell) {
      if (2 * (store_.size() + 1) > slots_.size()) grow();
      Cell& made = store_.emplace_back(cell);
      place(key, &made);
      return made;
    }

   private:
    struct Slot {
      std::uint64_t key = 0;  // the cell's key + 1; 0: empty
      Cell* cell = nullptr;
    };
    std::size_t slot_of(std::uint64_t key) const {
      return static_cast<std::size_t>((key * 0x9E3779B97F4A7C15ULL) >> shift_);
    }
    void place(std::uint64_t key, Cell* cell) {
      std::size_t i = slot_of(key);
      while (slots_[i].key != 0) i = (i + 1) & (slots_.size() - 1);
      slots_[i] = {key + 1, cell};
    }
    void grow() {
      std::vector<Slot> old = std::move(slots_);
      const std::size_t size = std::max<std::size_t>(1024, 2 * old.size());
      slots_.assign(size, Slot{});
      shift_ = 64 - static_cast<int>(std::log2(static_cast<double>(size)) + 0.5);
      for (const Slot& s : old)
        if (s.key != 0) place(s.key - 1, s.cell);
    }
    std::vector<Slot> slots_;
    std::deque<Cell> store_;
    int shift_ = 64;
  };
  mutable CellMap cells, coarse_cells;
  // The lists, in chunks that never move (a growing vector's copies cost more than filling the
  // lists on a first relaxation).
  static constexpr int kChunk = 16384;
  mutable std::vector<std::unique_ptr<Candidate[]>> candidates;
  mutable int chunk_used = kChunk;
  // The binning: cells of `bin` mm, each with the faces whose bounding box meets it (CSR).
  double bin = 1, inv_bin = 1;
  Eigen::Vector3d bin_origin{0, 0, 0};
  std::array<long, 3> bin_dims{0, 0, 0};
  std::vector<std::uint32_t> bin_start;  // size cells + 1
  std::vector<int> bin_faces;
  mutable std::vector<std::uint32_t> stamp;  // per face: the gather that last saw it
  mutable std::uint32_t gather_id = 0;
  mutable std::vector<std::pair<double, int>> gathered;

  Impl(const TriangleMesh& mesh, MeshSign s) : surface(mesh), vertices(mesh.vertices), faces(mesh.faces), sign(s) {
    face_normals.resize(mesh.faces.size());
    double volume6 = 0;  // signed volume: > 0 when the faces wind outward
    double edge_sum = 0;
    for (std::size_t i = 0; i < mesh.faces.size(); ++i) {
      const auto& f = mesh.faces[i];
      const Eigen::Vector3d& a = mesh.vertices[f[0]];
      const Eigen::Vector3d& b = mesh.vertices[f[1]];
      const Eigen::Vector3d& c = mesh.vertices[f[2]];
      const Eigen::Vector3d n = (b - a).cross(c - a);
      face_normals[i] = n.norm() > 0 ? Eigen::Vector3d(n.normalized()) : Eigen::Vector3d::Zero();
      volume6 += a.dot(b.cross(c));
      edge_sum += (b - a).norm() + (c - b).norm() + (a - c).norm();
    }
    if (volume6 < 0)
      for (auto& n : face_normals) n = -n;
    face_offsets.resize(mesh.faces.size());
    for (std::size_t i = 0; i < mesh.faces.size(); ++i) face_offsets[i] = face_normals[i].dot(mesh.vertices[mesh.faces[i][0]]);
    // Coarse cells of the mean edge: near the wall one lists a few dozen faces, cheap to gather
    // from the bins.
    h = std::clamp(1.0 * edge_sum / (3.0 * static_cast<double>(mesh.faces.size())), 0.05, 5.0);
    fine = h / kSplit;
    inv_fine = kSplit / h;
    fine_half_diagonal = 0.5 * std::sqrt(3.0) * fine;
    coarse_half_diagonal = 0.5 * std::sqrt(3.0) * h;
    build_bins(mesh);
  }

  void build_bins(const TriangleMesh& mesh) {
    Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity()), hi = -lo;
    for (const auto& v : mesh.vertices) lo = lo.cwiseMin(v), hi = hi.cwiseMax(v);
    const Eigen::Vector3d extent = (hi - lo).cwiseMax(1e-9);
    // Twice the mean edge, coarser when the table would pass 2 million cells.
    bin = std::max(2.0 * h, std::cbrt(extent.prod() / 2.0e6));
    inv_bin = 1.0 / bin;
    bin_origin = lo;
    for (int a = 0; a < 3; ++a) bin_dims[a] = static_cast<long>(std::floor(extent(a) * inv_bin)) + 1;
    const std::size_t count = static_cast<std::size_t>(bin_dims[0] * bin_dims[1] * bin_dims[2]);
    std::vector<std::pair<std::uint32_t, int>> entries;
    for (std::size_t i = 0; i < mesh.faces.size(); ++i) {
      if (face_normals[i].squaredNorm() == 0) continue;  // degenerate: never the only nearest face
      const auto& f = mesh.faces[i];
      const Eigen::Vector3d a = mesh.vertices[f[0]], b = mesh.vertices[f[1]], c = mesh.vertices[f[2]];
      const auto c0 = bin_of(a.cwiseMin(b).cwiseMin(c)), c1 = bin_of(a.cwiseMax(b).cwiseMax(c));
      for (long x = c0[0]; x <= c1[0]; ++x)
        for (long y = c0[1]; y <= c1[1]; ++y)
          for (long z = c0[2]; z <= c1[2]; ++z) entries.emplace_back(bin_index(x, y, z), static_cast<int>(i));
    }
    std::sort(entries.begin(), entries.end());
    bin_start.assign(count + 1, 0);
    for (const auto& e : entries) ++bin_start[e.first + 1];
    for (std::size_t k = 0; k < count; ++k) bin_start[k + 1] += bin_start[k];
    bin_faces.resize(entries.size());
    for (std::size_t k = 0; k < entries.size(); ++k) bin_faces[k] = entries[k].second;
    stamp.assign(mesh.faces.size(), 0);
  }
  // The bin index of coordinate x along axis a, clamped to the binning.
  long bin_along(int a, double x) const {
    return std::clamp(static_cast<long>(std::floor((x - bin_origin(a)) * inv_bin)), 0L, bin_dims[a] - 1);
  }
  std::array<long, 3> bin_of(const Eigen::Vector3d& p) const { return {bin_along(0, p.x()), bin_along(1, p.y()), bin_along(2, p.z())}; }
  std::uint32_t bin_index(long x, long y, long z) const {
    return static_cast<std::uint32_t>((z * bin_dims[1] + y) * bin_dims[0] + x);
  }

  // The non-degenerate faces within `radius` of c with their distances (into `gathered`), from
  // the bins that meet the ball (clipped to the binning, outside which no face lies).
  void gather_faces(const Eigen::Vector3d& c, double radius) const {
    gathered.clear();
    if (++gather_id == 0) {
      std::fill(stamp.begin(), stamp.end(), 0);
      gather_id = 1;
    }
    const auto c0 = bin_of(c - Eigen::Vector3d::Constant(radius)), c1 = bin_of(c + Eigen::Vector3d::Constant(radius));
    const double r2 = radius * radius;
    // Squared distance from c to the slab of bin index i along axis a (0 inside it).
    auto gap2 = [&](int a, long i) {
      const double lo = bin_origin(a) + static_cast<double>(i) * bin, hi = lo + bin;
      const double d = c(a) < lo ? lo - c(a) : (c(a) > hi ? c(a) - hi : 0.0);
      return d * d;
    };
    // Only the bins that meet the ball, not all of its box (a face within the radius has a point
    // there, and it is listed in the bin of that point): about half of them on a wide ball.
    for (long z = c0[2]; z <= c1[2]; ++z)
      for (long y = c0[1]; y <= c1[1]; ++y) {
        const double yz2 = gap2(2, z) + gap2(1, y);
        if (yz2 > r2) continue;
        // The x range of this row within the ball.
        const double half = std::sqrt(r2 - yz2);
        const long x0 = std::max(c0[0], bin_along(0, c.x() - half));
        const long x1 = std::min(c1[0], bin_along(0, c.x() + half));
        if (x0 > x1) continue;
        const std::uint32_t row = bin_index(0, y, z);
        for (std::uint32_t k = bin_start[row + x0]; k < bin_start[row + x1 + 1]; ++k) {
          const int f = bin_faces[k];
          const std::size_t fi = static_cast<std::size_t>(f);
          if (stamp[fi] == gather_id) continue;
          stamp[fi] = gather_id;
          gather_if_within(c, radius, f);
        }
      }
  }

  // Face f with its distance into `gathered` when it lies within `radius` of c.
  void gather_if_within(const Eigen::Vector3d& c, double radius, int f) const {
    const std::size_t fi = static_cast<std::size_t>(f);
    if (std::abs(face_normals[fi].dot(c) - face_offsets[fi]) > radius) return;  // its plane is farther
    const auto& t = faces[fi];
    const double d2 = (c - closest_point_on_triangle(c, vertices[t[0]], vertices[t[1]], vertices[t[2]])).squaredNorm();
    if (d2 <= radius * radius) gathered.emplace_back(std::sqrt(d2), f);
  }

  // Sign of p from its closest point and face (MeshSign).
  double sign_of(const Eigen::Vector3d& p, const Eigen::Vector3d& point, int face) const {
    if (sign == MeshSign::InsideTest) return surface.inside(p) ? -1.0 : 1.0;
    return (p - point).dot(face_normals[static_cast<std::size_t>(face)]) < 0 ? -1.0 : 1.0;
  }

  static std::uint64_t key_of(long x, long y, long z) {
    return (static_cast<std::uint64_t>(x & 0x1FFFFF) << 42) | (static_cast<std::uint64_t>(y & 0x1FFFFF) << 21) |
           static_cast<std::uint64_t>(z & 0x1FFFFF);
  }
  static long floor_div(long a, long b) { return a >= 0 ? a / b : -((-a + b - 1) / b); }

  Cell& coarse_cell(long x, long y, long z) const {
    const std::uint64_t key = key_of(x, y, z);
    if (Cell* found = coarse_cells.find(key)) return *found;
    Cell cell;
    cell.centre = Eigen::Vector3d((x + 0.5) * h, (y + 0.5) * h, (z + 0.5) * h);
    const geometry::SurfaceDistance::Closest c = surface.closest(cell.centre);
    set_centre(cell, c.point_mm, c.face);
    return coarse_cells.insert(key, cell);
  }

  // The fine cell of p (its centre distance not yet known: list_fine()).
  Cell& cell_of(const Eigen::Vector3d& p) const {
    const long x = static_cast<long>(std::floor(p.x() * inv_fine)), y = static_cast<long>(std::floor(p.y() * inv_fine)),
               z = static_cast<long>(std::floor(p.z() * inv_fine));
    const bool indexable = std::abs(x) < (1L << 20) && std::abs(y) < (1L << 20) && std::abs(z) < (1L << 20);
    if (!indexable) {
      static thread_local Cell far;  // beyond the key range: the tree, every time
      far = Cell{};
      far.indexable = false;
      far.count = -2;
      return far;
    }
    const std::uint64_t key = key_of(x, y, z);
    if (Cell* found = cells.find(key)) return *found;
    Cell cell;
    cell.centre = Eigen::Vector3d((x + 0.5) * fine, (y + 0.5) * fine, (z + 0.5) * fine);
    cell.coarse = &coarse_cell(floor_div(x, kSplit), floor_div(y, kSplit), floor_div(z, kSplit));
    return cells.insert(key, cell);
  }

  // The cell whose list answers queries in fine cell `cell`: the fine cell itself once listed,
  // which it is at its (kColdQueries + 1)-th query; its coarse cell before. Listing a fine cell
  // costs a few queries on the coarse list, and most fine cells that a relaxation visits see only
  // a few queries: listed at their first, gwsim reproduce's grids took 12% longer than with
  // the coarse cells alone; at their ninth, 22-27% less.
  Cell& answering(Cell& cell) const {
    if (cell.count != -1 || cell.coarse == nullptr) return cell;
    if (++cell.queries <= kColdQueries) return *cell.coarse;
    list_fine(cell);
    return cell;
  }

  double half_diagonal(const Cell& cell) const {
    return cell.coarse != nullptr ? fine_half_diagonal : coarse_half_diagonal;
  }

  // Every point of `cell` (fine or coarse, its centre distance known) lies deeper than depth_mm
  // inside the lumen.
  bool deeper_than(const Cell& cell, double depth_mm) const {
    return cell.indexable && cell.centre_inside && cell.centre_distance - half_diagonal(cell) >= depth_mm;
  }

  // The cell's centre distance and side, from the point and face nearest its centre.
  void set_centre(Cell& cell, const Eigen::Vector3d& point, int face) const {
    cell.centre_distance = (point - cell.centre).norm();
    cell.centre_inside = sign_of(cell.centre, point, face) < 0;
  }

  // Far from the wall the ball would hold hundreds of faces: the tree, without gathering them.
  bool too_far(const Cell& cell) const { return cell.centre_distance > 8 * h; }
  double list_radius(const Cell& cell) const {
    return cell.centre_distance + 2 * half_diagonal(cell) + 1e-9 * (1 + cell.centre_distance);
  }

  // Appends `gathered` (sorted) as the cell's candidates.
  void set_candidates(Cell& cell) const {
    if (gathered.empty() || static_cast<int>(gathered.size()) > kMaxCandidates) {
      cell.count = -2;
      return;
    }
    std::sort(gathered.begin(), gathered.end());
    cell.count = static_cast<int>(gathered.size());
    static_assert(kMaxCandidates <= kChunk);
    if (chunk_used + cell.count > kChunk) {
      candidates.push_back(std::make_unique<Candidate[]>(kChunk));
      chunk_used = 0;
    }
    Candidate* out = candidates.back().get() + chunk_used;
    chunk_used += cell.count;
    cell.list = out;
    for (const auto& [d, f] : gathered) {
      float key = static_cast<float>(d);
      if (static_cast<double>(key) > d) key = std::nextafter(key, -std::numeric_limits<float>::infinity());
      *out++ = {face_normals[static_cast<std::size_t>(f)], face_offsets[static_cast<std::size_t>(f)], key, f};
    }
  }

  // A coarse cell's list from the bins, or the tree when the cell is too far from the wall.
  void list_from_bins(Cell& cell) const {
    if (too_far(cell)) {
      cell.count = -2;
      return;
    }
    gather_faces(cell.centre, list_radius(cell));
    set_candidates(cell);
  }

  // A fine cell's centre distance and list: the faces of its coarse cell's within its radius (see
  // Impl), or the tree when the coarse cell answers from the tree. A fine cell answers as its
  // coarse cell did before it was listed: a scan of either list finds the same face and point,
  // but the tree computes them its own way, and a point whose answer came from the tree at one
  // query and from a list at another (its fine cell listed from the bins meanwhile, or, too far,
  // sent to the tree) got values a rounding apart depending on the queries before it (a
  // selection sweep's result then depended on how its jobs were spread over threads).
  void list_fine(Cell& cell) const {
    Cell& c = *cell.coarse;
    Eigen::Vector3d point;
    int face = -1;
    closest(cell.centre, c, point, face);  // lists the coarse cell first when it is not yet
    set_centre(cell, point, face);
    if (c.count < 0) {
      cell.count = -2;
      return;
    }
    gathered.clear();
    const double radius = list_radius(cell);
    const double reach = (radius + (cell.centre - c.centre).norm()) * (1 + 1e-12) + 1e-12;
    for (const Candidate* f = c.list; f != c.list + c.count; ++f) {
      if (static_cast<double>(f->key) > reach) break;  // farther than the radius from the fine centre
      gather_if_within(cell.centre, radius, f->face);
    }
    set_candidates(cell);
  }

  // Closest face and point among a listed cell's candidates (ties: the lower face index).
  void scan(const Eigen::Vector3d& p, const Cell& cell, Eigen::Vector3d& point, int& face) const {
    double best2 = std::numeric_limits<double>::infinity(), best = best2;
    face = -1;
    point = p;  // replaced by the first candidate (a listed cell has at least one)
    const double t = (p - cell.centre).norm() * (1 + 1e-12) + 1e-12;
    for (const Candidate* k = cell.list; k != cell.list + cell.count; ++k) {
      const Candidate& c = *k;
      if (static_cast<double>(c.key) - t > best) break;  // farther than best from p
      // The distance to the face's plane bounds the distance to the face from below.
      if (std::abs(c.normal.dot(p) - c.offset) > best * (1 + 1e-12) + 1e-12) continue;
      const auto& tri = faces[static_cast<std::size_t>(c.face)];
      const Eigen::Vector3d q = closest_point_on_triangle(p, vertices[tri[0]], vertices[tri[1]], vertices[tri[2]]);
      const double d2 = (p - q).squaredNorm();
      if (d2 < best2 || (d2 == best2 && c.face < face)) best2 = d2, best = std::sqrt(d2), point = q, face = c.face;
    }
  }

  // Closest face and point of p from the list of `cell` (answering()'s; ties: the lower face index).
  void closest(const Eigen::Vector3d& p, Cell& cell, Eigen::Vector3d& point, int& face) const {
    if (cell.count == -1) list_from_bins(cell);
    if (cell.count < 0) {
      const geometry::SurfaceDistance::Closest c = surface.closest(p);
      point = c.point_mm;
      face = c.face;
      return;
    }
    scan(p, cell, point, face);
  }

  double evaluate(const Eigen::Vector3d& p, Cell& cell, Eigen::Vector3d* gradient) const {
    Eigen::Vector3d point;
    int face = -1;
    closest(p, cell, point, face);
    const Eigen::Vector3d diff = p - point;
    const double dist = diff.norm();
    const double s = sign_of(p, point, face);
    if (gradient)
      *gradient = dist > 1e-12 ? Eigen::Vector3d(s * diff / dist) : face_normals[static_cast<std::size_t>(face)];
    return s * dist;
  }
};

MeshWallDistance::MeshWallDistance(const TriangleMesh& mesh, MeshSign sign)
    : impl_(std::make_unique<Impl>(mesh, sign)) {}
MeshWallDistance::~MeshWallDistance() = default;
MeshWallDistance::MeshWallDistance(MeshWallDistance&&) noexcept = default;
MeshWallDistance& MeshWallDistance::operator=(MeshWallDistance&&) noexcept = default;

double MeshWallDistance::evaluate(const Eigen::Vector3d& p, Eigen::Vector3d* gradient) const {
  return impl_->evaluate(p, impl_->answering(impl_->cell_of(p)), gradient);
}

double MeshWallDistance::evaluate_near_wall(const Eigen::Vector3d& p, Eigen::Vector3d* gradient,
                                            double depth_mm) const {
  Impl::Cell& fine = impl_->cell_of(p);
  // Every point of a cell is at least centre_distance - e from the surface, on the centre's side.
  // An unlisted fine cell asks its coarse cell first, so that deep queries do not count towards
  // listing it.
  const bool deep_coarse = fine.count == -1 && fine.coarse != nullptr && impl_->deeper_than(*fine.coarse, depth_mm);
  Impl::Cell* cell = deep_coarse ? nullptr : &impl_->answering(fine);
  if (deep_coarse || impl_->deeper_than(*cell, depth_mm)) {
    if (gradient) gradient->setZero();
    return -depth_mm;
  }
  return clamp_to_depth(impl_->evaluate(p, *cell, gradient), gradient, depth_mm);
}

// Over a tenth of the mean edge (the default's 1e-4 mm sees a crease only right on it). A faceted
// wall is flat on its faces and all its curvature sits in the creases: spread over that width, a
// contact sliding towards a crease meets it in the Newton model a little before it reaches it.
// Measured against the 1e-4 mm step (and against the exact feature-wise form, 0 on faces): fewer
// iterations on the aorta and about half the time in gwsim reproduce's relaxations on its coarser
// meshes.
Eigen::Matrix3d MeshWallDistance::hessian(const Eigen::Vector3d& p) const {
  return central_difference_hessian(*this, p, Impl::kHessianStep * impl_->h);
}

// Deeper, a point's stencil has the same nearest face at all six points more often than not
// (its Hessian 0 to rounding on a flat stretch of wall), and each query scans the faces within about
// its depth. Measured against the whole lumen (infinity) on the vmtk aorta bench and both
// reproduce grids at 2, 2.5, 3, 4 and 6 mean edges, 3 was the fastest (vmtk/50 6.7 -> 3.4 ms,
// grids 11-16% less relaxation time) with energies within 0.1% of the whole lumen's.
double MeshWallDistance::curvature_depth_mm() const { return Impl::kCurvatureDepth * impl_->h; }

// ---------------------------------------------------------------------------------------------
// The tube is the union of tapered capsules around the centerline segments, and its signed
// distance the smallest capsule value f_s(p) = |p - c_s(p)| - r_s(c_s(p)) (c_s the nearest point of
// segment s): continuous across forks (the nearest-axis-point rule is not: it jumps where a thin
// branch leaves a wide trunk) and exactly segmentation::TubeModel::signed_distance of the same
// polylines. The relaxation queries thousands of points per iteration: a hierarchy of bounding
// spheres over consecutive segments answers them, and neighbourhoods (gather) collect their
// candidates through it. (A uniform grid of cells as wide as the largest radius, scanned over the
// 27 cells around a query, was slower on every bench tube: a wide vessel drawn as a dense polyline
// puts hundreds of segments in a cell, and points off the tube had to scan every segment.)
struct CenterlineWallDistance::Impl {
  struct Segment {
    Eigen::Vector3d a, e;  // start, end - start
    double inv_len2 = 0;   // 1 / |e|^2 (0 for a degenerate segment)
    double r0 = 0, r1 = 0, r_max = 0;
    double lipschitz = 1;  // of the capsule value: sqrt(1 + k^2), k the radius slope
  };
  double lipschitz_max = 1;
  std::vector<Segment> segments;
  double r_max = 0;

  explicit Impl(const Centerline& c) {
    for (const auto& n : c.nodes) r_max = std::max(r_max, n.radius_mm);
    for (const auto& b : c.branches)
      for (std::size_t s = 0; s + 1 < b.nodes.size(); ++s) {
        const auto& n0 = c.nodes[b.nodes[s]];
        const auto& n1 = c.nodes[b.nodes[s + 1]];
        Segment g;
        g.a = n0.position_mm;
        g.e = n1.position_mm - n0.position_mm;
        const double l2 = g.e.squaredNorm();
        g.inv_len2 = l2 > 0 ? 1.0 / l2 : 0.0;
        g.r0 = n0.radius_mm;
        g.r1 = n1.radius_mm;
        g.r_max = std::max(g.r0, g.r1);
        // Where the nearest axis point is interior the value's gradient is the unit radial
        // direction less k times the axis (the radius term), of length sqrt(1 + k^2); past the
        // ends it is a distance to a point.
        const double k = std::abs(g.r1 - g.r0) * std::sqrt(g.inv_len2);
        g.lipschitz = std::sqrt(1 + k * k);
        lipschitz_max = std::max(lipschitz_max, g.lipschitz);
        segments.push_back(g);
      }
    if (!segments.empty()) build_node(0, static_cast<int>(segments.size()));
  }

  struct Near {
    double value = std::numeric_limits<double>::infinity();  // f_s(p) of the best segment
    double dist = 0;
    double radius = 0;
    Eigen::Vector3d diff{0, 0, 0};
    Eigen::Vector3d radius_gradient{0, 0, 0};  // d radius / d p (a tapering segment, interior)
    int segment = -1;
    bool interior = false;  // the nearest axis point lies inside the segment
  };

  // The parameter of the axis point nearest p.
  static double nearest_parameter(const Segment& g, const Eigen::Vector3d& p) {
    return std::clamp((p - g.a).dot(g.e) * g.inv_len2, 0.0, 1.0);
  }

  struct Best {
    double value = std::numeric_limits<double>::infinity();
    int segment = -1;
    double t = 0;
    // Value f of segment i beats the best so far: lower, or a tie with a lower index (so that the
    // order in which segments are offered does not matter).
    bool beaten_by(double f, int i) const { return f < value || (f == value && i < segment); }
    // Segment i's value at p, kept when it beats the best. The square root is skipped when even
    // the segment's largest radius cannot win; with a margin, so that a tie is never skipped by
    // rounding (that would make the answer depend on the order of the scan). True when it is kept.
    bool consider(const Segment& g, int i, const Eigen::Vector3d& p) {
      const double t_i = nearest_parameter(g, p);
      const double d2 = (p - g.a - t_i * g.e).squaredNorm();
      const double bound = value + g.r_max;
      // (No best yet: bound is +inf and the test passes.)
      if (bound < 0 || d2 > bound * bound * (1 + 1e-12) + 1e-300) return false;
      const double f = std::sqrt(d2) - (g.r0 + t_i * (g.r1 - g.r0));
      if (!beaten_by(f, i)) return false;
      value = f, segment = i, t = t_i;
      return true;
    }
  };

  void finish(const Eigen::Vector3d& p, const Best& b, Near& out) const {
    const Segment& g = segments[b.segment];
    out.diff = p - (g.a + b.t * g.e);
    out.dist = out.diff.norm();
    out.radius = (1 - b.t) * g.r0 + b.t * g.r1;
    out.value = b.value;
    out.segment = b.segment;
    out.interior = b.t > 0 && b.t < 1 && g.inv_len2 > 0;
    if (out.interior) out.radius_gradient = (g.r1 - g.r0) * g.inv_len2 * g.e;
  }

  void nearest(const Eigen::Vector3d& p, Near& out) const { finish(p, nearest_segment(p), out); }
  Best nearest_in(const WallNeighbourhood& hood, const Eigen::Vector3d& p,
                  double stop_below = -std::numeric_limits<double>::infinity()) const;
  Eigen::Matrix3d hessian_of(const Near& n) const;

  static double value_of(const Near& n, Eigen::Vector3d* gradient) {
    // The radius term: the interpolated radius varies with the nearest axis point's parameter
    // (a tapering segment); without it the gradient is wrong along a stenosis.
    if (gradient)
      *gradient = (n.dist > 1e-12 ? Eigen::Vector3d(n.diff / n.dist) : Eigen::Vector3d::Zero()) - n.radius_gradient;
    return n.value;
  }

  // A hierarchy of bounding spheres over runs of consecutive segments (a polyline is spatially
  // coherent, so halving the index range halves the space): each node bounds its segments' axes
  // and knows their largest radius, so a node farther than bound + that radius holds no segment
  // whose value can be <= bound.
  struct Node {
    Eigen::Vector3d centre{0, 0, 0};
    double radius = 0, r_max = 0;
    int begin = 0, end = 0;   // segment range
    int left = -1, right = -1;  // children (leaves: -1)
  };
  std::vector<Node> nodes;
  int build_node(int begin, int end) {
    Node nd;
    nd.begin = begin;
    nd.end = end;
    Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity()), hi = -lo;
    for (int i = begin; i < end; ++i) {
      const Segment& g = segments[static_cast<std::size_t>(i)];
      lo = lo.cwiseMin(g.a).cwiseMin(g.a + g.e);
      hi = hi.cwiseMax(g.a).cwiseMax(g.a + g.e);
      nd.r_max = std::max(nd.r_max, g.r_max);
    }
    nd.centre = 0.5 * (lo + hi);
    nd.radius = 0.5 * (hi - lo).norm();
    const int id = static_cast<int>(nodes.size());
    nodes.push_back(nd);
    if (end - begin > 4) {
      const int mid = begin + (end - begin) / 2;
      const int l = build_node(begin, mid), r = build_node(mid, end);
      nodes[static_cast<std::size_t>(id)].left = l;
      nodes[static_cast<std::size_t>(id)].right = r;
    }
    return id;
  }

  // A lower bound on the values at p of node nd's segments: the distance to its sphere less its
  // largest radius.
  static double lower_bound(const Node& nd, const Eigen::Vector3d& p) {
    return (p - nd.centre).norm() - nd.radius - nd.r_max;
  }

  // Depth-first over the hierarchy: a node for which skip(node) is true (from its lower_bound)
  // is passed over; leaf(begin, end) gets the segment ranges reached. With nearer_first the
  // child with the lower bound goes first (a shrinking bound prunes more), else the left one.
  template <class Skip, class Leaf>
  void walk(const Eigen::Vector3d& p, bool nearer_first, Skip&& skip, Leaf&& leaf) const {
    if (nodes.empty()) return;
    std::array<int, 128> stack;
    int top = 0;
    stack[top++] = 0;
    auto lower = [&](int id) { return lower_bound(nodes[static_cast<std::size_t>(id)], p); };
    while (top > 0) {
      const int id = stack[--top];
      const Node& nd = nodes[static_cast<std::size_t>(id)];
      if (skip(nd)) continue;
      if (nd.left < 0 || top + 2 > static_cast<int>(stack.size())) {
        leaf(nd.begin, nd.end);
        continue;
      }
      const bool left_first = !nearer_first || lower(nd.left) <= lower(nd.right);
      stack[top++] = left_first ? nd.right : nd.left;
      stack[top++] = left_first ? nd.left : nd.right;
    }
  }

  // Calls visit(i, value of segment i at p) for every segment whose value at p can be <= `bound`
  // (at least those; each once). A node is skipped when its lower bound exceeds `bound` by
  // 1e-9 mm, which the squared distance tells without a square root (a gather walks a dozen
  // nodes); the margin is far above the rounding of either form, so no node that can hold such
  // a segment is skipped.
  template <class Visit>
  void segments_below(const Eigen::Vector3d& p, double bound, Visit&& visit) const {
    auto skip = [&p, bound](const Node& nd) {
      const double reach = bound + nd.radius + nd.r_max + 1e-9;
      return reach < 0 || (p - nd.centre).squaredNorm() > reach * reach;
    };
    walk(p, false, skip, [&](int begin, int end) {
      for (int i = begin; i < end; ++i) visit(i, capsule_value(segments[static_cast<std::size_t>(i)], p));
    });
  }

  double capsule_value(const Segment& g, const Eigen::Vector3d& p) const {
    const double t = nearest_parameter(g, p);
    return (p - g.a - t * g.e).norm() - (g.r0 + t * (g.r1 - g.r0));
  }

  // The nearest segment (ties: the lower index) through the sphere hierarchy, nearer child first,
  // a node skipped when even its widest segment's value at its nearest point cannot reach the
  // best (with a margin: a tie is never skipped).
  Best nearest_segment(const Eigen::Vector3d& p) const {
    Best best;
    auto skip = [&p, &best](const Node& nd) {
      const double lb = lower_bound(nd, p);
      return lb - 1e-9 * (1 + std::abs(lb)) > best.value;
    };
    walk(p, true, skip, [&](int begin, int end) {
      for (int i = begin; i < end; ++i) best.consider(segments[static_cast<std::size_t>(i)], i, p);
    });
    return best;
  }
};

CenterlineWallDistance::CenterlineWallDistance(const Centerline& centerline) {
  if (centerline.branches.empty()) throw InvalidInputError("centerline", "has no branches");
  for (const auto& node : centerline.nodes)
    if (!(std::isfinite(node.radius_mm) && node.radius_mm > 0))
      throw InvalidInputError("centerline", "every node needs a radius > 0");
  impl_ = std::make_unique<Impl>(centerline);
}
CenterlineWallDistance::~CenterlineWallDistance() = default;
CenterlineWallDistance::CenterlineWallDistance(CenterlineWallDistance&&) noexcept = default;
CenterlineWallDistance& CenterlineWallDistance::operator=(CenterlineWallDistance&&) noexcept = default;

double CenterlineWallDistance::max_slope() const { return impl_->lipschitz_max; }

double CenterlineWallDistance::evaluate(const Eigen::Vector3d& p, Eigen::Vector3d* gradient) const {
  Impl::Near n;
  impl_->nearest(p, n);
  return Impl::value_of(n, gradient);
}

// Segment s can be nearest at a point p of the ball only if f_s(p) <= f_b(p) for the segment b
// nearest the centre c; f_s(p) >= f_s(c) - L_s radius and f_b(p) <= f_b(c) + L_b radius, so every
// segment with f_s(c) - L_s radius > f_b(c) + L_b radius loses everywhere in the ball.
void CenterlineWallDistance::gather(const Eigen::Vector3d& c, double radius_mm, WallNeighbourhood& hood,
                                    const WallNeighbourhood* nearby) const {
  const Impl& m = *impl_;
  // A segment u whose value at c bounds the smallest from above: the nearest at the centre of the
  // hood's old ball, or else of `nearby`'s, and down the polyline from there (a relaxation
  // re-gathers a hood a little way along the wire, or, when a long step has thrown the segment
  // far from its old ball, one segment length from the previous segment's new one), or else the
  // global search. Every segment kept below has
  //   f_s(c) <= f_b(c) + (L_b + L_s) radius + pad <= f_u(c) + (L + L_max) radius + pad
  // for any L >= L_b (f_b >= -r_max bounds the pad): one walk of the hierarchy with L = L_u visits
  // them all and the nearest with them, unless the nearest b turns out steeper than u, when the
  // walk is redone with L = L_max. The same neighbourhood as from the global search either way.
  double upper = std::numeric_limits<double>::infinity();
  int seed = -1;
  // Only from a ball nearby: from one far along the wire the descent below could end in the
  // wrong turn of a coil (a poor bound, a long walk).
  auto near_c = [&](const WallNeighbourhood* h) {
    return h != nullptr && !h->items.empty() && (c - h->centre_mm).squaredNorm() <= 4 * h->radius_mm * h->radius_mm;
  };
  const WallNeighbourhood* from = near_c(&hood) ? &hood : near_c(nearby) ? nearby : nullptr;
  if (from != nullptr) {
    seed = from->items.front();  // the nearest at its centre
    upper = m.capsule_value(m.segments[static_cast<std::size_t>(seed)], c);
    // Down the polyline (consecutive segments are neighbours along a branch).
    const int count = static_cast<int>(m.segments.size());
    const int start = seed;
    for (const int step : {-1, 1})
      for (int i = start + step; i >= 0 && i < count; i += step) {
        const double f = m.capsule_value(m.segments[static_cast<std::size_t>(i)], c);
        if (!(f < upper)) break;
        upper = f, seed = i;
      }
  } else {
    const Impl::Best best = m.nearest_segment(c);
    upper = best.value, seed = best.segment;
  }
  const double pad_bound = 1e-9 * (1 + std::max(std::abs(upper), m.r_max) + radius_mm);
  // Reused across calls (a relaxation gathers thousands of times); one per thread, as callers
  // of one wall may be on several.
  thread_local std::vector<std::pair<double, int>> kept;
  double slope = m.segments[static_cast<std::size_t>(seed)].lipschitz;
  double best_value = 0, limit = 0;
  for (;;) {
    kept.clear();
    // Segments above the bound can neither be the nearest at c nor pass the filter below.
    const double bound = upper + (slope + m.lipschitz_max) * radius_mm + pad_bound;
    m.segments_below(c, bound, [&](int i, double f) {
      if (f <= bound) kept.emplace_back(f, i);
    });
    // The nearest at c, by the global search's rule.
    Impl::Best nearest;
    for (const auto& [f, i] : kept)
      if (nearest.beaten_by(f, i)) nearest.value = f, nearest.segment = i;
    best_value = nearest.value;
    const double best_slope = m.segments[static_cast<std::size_t>(nearest.segment)].lipschitz;
    limit = best_value + best_slope * radius_mm + 1e-9 * (1 + std::abs(best_value) + radius_mm);
    if (best_slope <= slope) break;
    slope = m.lipschitz_max;
  }
  // Included segments have f_s(c) <= limit + L_s radius.
  kept.erase(std::remove_if(kept.begin(), kept.end(),
                            [&](const std::pair<double, int>& e) {
                              return e.first - m.segments[static_cast<std::size_t>(e.second)].lipschitz * radius_mm > limit;
                            }),
             kept.end());
  hood.centre_mm = c;
  hood.radius_mm = radius_mm;
  hood.items.clear();
  hood.keys_mm.clear();
  // By value at the centre: a query at distance t from it can stop at the first segment whose
  // value there, less L t, exceeds the best found (L the largest among the kept: a taper far away,
  // a stenosis or a noisy radius, does not widen every query's scan).
  std::sort(kept.begin(), kept.end());
  hood.key_slope = 1;
  for (const auto& [f, i] : kept) {
    hood.items.push_back(i), hood.keys_mm.push_back(f);
    hood.key_slope = std::max(hood.key_slope, m.segments[i].lipschitz);
  }
}

// The hood's candidates in order of their value at its centre: a query at distance t from it stops
// at the first whose value there, less L t, exceeds the best found (same answer as the global
// search; the caller checks that the hood covers p), or once the best is below `stop_below` (a
// caller that clamps there needs no more).
CenterlineWallDistance::Impl::Best CenterlineWallDistance::Impl::nearest_in(const WallNeighbourhood& hood,
                                                                            const Eigen::Vector3d& p,
                                                                            double stop_below) const {
  Best best;
  const double reach = hood.key_slope * (p - hood.centre_mm).norm() * (1 + 1e-9) + 1e-9;
  for (std::size_t k = 0; k < hood.items.size(); ++k) {
    if (hood.keys_mm[k] - reach > best.value) break;
    if (best.consider(segments[hood.items[k]], hood.items[k], p) && best.value < stop_below) break;
  }
  return best;
}

double CenterlineWallDistance::evaluate_near_wall_in(const WallNeighbourhood& hood, const Eigen::Vector3d& p,
                                                     Eigen::Vector3d* gradient, double depth_mm, int* feature) const {
  if (feature) *feature = -1;
  if (!hood.covers(p)) return evaluate_near_wall(p, gradient, depth_mm);
  Impl::Near n;
  const Impl::Best best = impl_->nearest_in(hood, p, -depth_mm);
  // Below -depth the search may have stopped before the nearest segment.
  if (feature && !(best.value < -depth_mm)) *feature = best.segment;
  impl_->finish(p, best, n);
  return clamp_to_depth(Impl::value_of(n, gradient), gradient, depth_mm);
}

// Distance to a line (nearest point inside a segment) or to a point (a node).
Eigen::Matrix3d CenterlineWallDistance::Impl::hessian_of(const Near& n) const {
  if (n.dist < 1e-9) return Eigen::Matrix3d::Zero();
  const Eigen::Vector3d g = n.diff / n.dist;
  Eigen::Matrix3d H = Eigen::Matrix3d::Identity() - g * g.transpose();
  if (n.interior) {
    // The unit axis, here rather than in finish(): only a Hessian needs it.
    const Segment& s = segments[static_cast<std::size_t>(n.segment)];
    const Eigen::Vector3d axis = s.e * std::sqrt(s.inv_len2);
    H -= axis * axis.transpose();
  }
  return H / n.dist;
}

Eigen::Matrix3d CenterlineWallDistance::hessian(const Eigen::Vector3d& p) const {
  Impl::Near n;
  impl_->nearest(p, n);
  return impl_->hessian_of(n);
}

Eigen::Matrix3d CenterlineWallDistance::hessian_in(const WallNeighbourhood& hood, const Eigen::Vector3d& p,
                                                   int feature) const {
  Impl::Near n;
  if (feature >= 0) {
    if (feature >= static_cast<int>(impl_->segments.size()))
      throw std::invalid_argument("CenterlineWallDistance::hessian_in: feature is not a segment index");
    // The nearest segment, known: only where on it (as the search computed it).
    Impl::Best best;
    best.segment = feature;
    best.t = Impl::nearest_parameter(impl_->segments[static_cast<std::size_t>(feature)], p);
    impl_->finish(p, best, n);
    return impl_->hessian_of(n);
  }
  if (!hood.covers(p)) return hessian(p);
  impl_->finish(p, impl_->nearest_in(hood, p), n);
  return impl_->hessian_of(n);
}

}  // namespace gwsim::relax
