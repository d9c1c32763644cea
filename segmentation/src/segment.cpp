#include "gwsim/segmentation/segment.h"

#include "parallel_for.h"

#include <gwsim/core/error.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numeric>

namespace gwsim::segmentation {
namespace {

using detail::parallel_for;
constexpr double kInf = std::numeric_limits<double>::infinity();

template <class T>
void check_volume(const Volume<T>& v, const char* field) {
  if (v.dims[0] <= 0 || v.dims[1] <= 0 || v.dims[2] <= 0) throw InvalidInputError(field, "volume has no voxels");
  if (v.voxels.size() != v.voxel_count()) throw InvalidInputError(field, "voxel buffer does not match dims");
}

void check_connectivity(int connectivity) {
  if (connectivity != 6 && connectivity != 26)
    throw InvalidInputError("connectivity", "must be 6 or 26, got " + std::to_string(connectivity));
}

// A FIFO over a flat vector whose consumed front is dropped now and then, so its memory is the
// BFS frontier, not every voxel ever queued.
class FlatQueue {
 public:
  void push(std::size_t v) { buf_.push_back(v); }
  bool empty() const { return head_ == buf_.size(); }
  std::size_t pop() {
    const std::size_t v = buf_[head_++];
    if (head_ >= (std::size_t{1} << 20) && 2 * head_ >= buf_.size()) {
      buf_.erase(buf_.begin(), buf_.begin() + static_cast<std::ptrdiff_t>(head_));
      head_ = 0;
    }
    return v;
  }
  void clear() {
    buf_.clear();
    head_ = 0;
  }

 private:
  std::vector<std::size_t> buf_;
  std::size_t head_ = 0;
};

// Neighbour visitor: calls f(neighbour_linear_index) for each in-grid neighbour of voxel idx.
class Neighbours {
 public:
  Neighbours(const Index3& dims, int connectivity) : nx_(dims[0]), ny_(dims[1]), nz_(dims[2]) {
    for (int dk = -1; dk <= 1; ++dk)
      for (int dj = -1; dj <= 1; ++dj)
        for (int di = -1; di <= 1; ++di) {
          const int manhattan = std::abs(di) + std::abs(dj) + std::abs(dk);
          if (manhattan == 0 || (connectivity == 6 && manhattan != 1)) continue;
          steps_.push_back({di, dj, dk});
          offsets_.push_back(static_cast<std::ptrdiff_t>(di) + static_cast<std::ptrdiff_t>(nx_) * (dj + static_cast<std::ptrdiff_t>(ny_) * dk));
        }
  }
  template <class F>
  void visit(std::size_t idx, F&& f) const {
    const std::int64_t slice = nx_ * ny_;
    const std::int64_t k = static_cast<std::int64_t>(idx) / slice;
    const std::int64_t rem = static_cast<std::int64_t>(idx) - k * slice;
    const std::int64_t j = rem / nx_, i = rem - j * nx_;
    if (i > 0 && j > 0 && k > 0 && i + 1 < nx_ && j + 1 < ny_ && k + 1 < nz_) {
      for (std::ptrdiff_t off : offsets_) f(static_cast<std::size_t>(static_cast<std::ptrdiff_t>(idx) + off));
      return;
    }
    for (std::size_t n = 0; n < steps_.size(); ++n) {
      const auto& s = steps_[n];
      const std::int64_t a = i + s[0], b = j + s[1], c = k + s[2];
      if (a < 0 || b < 0 || c < 0 || a >= nx_ || b >= ny_ || c >= nz_) continue;
      f(static_cast<std::size_t>(static_cast<std::ptrdiff_t>(idx) + offsets_[n]));
    }
  }

 private:
  std::int64_t nx_, ny_, nz_;
  std::vector<std::array<int, 3>> steps_;
  std::vector<std::ptrdiff_t> offsets_;
};

// Min and max of the finite values >= min_value.
bool value_range(const ImageVolume& image, double min_value, double& lo, double& hi) {
  lo = kInf;
  hi = -kInf;
  for (float v : image.voxels)
    if (std::isfinite(v) && v >= min_value) {
      lo = std::min(lo, double(v));
      hi = std::max(hi, double(v));
    }
  return lo <= hi;
}

struct Histogram {
  double lo = 0, width = 1;
  std::vector<double> counts;
  double edge(int bin) const { return lo + width * bin; }
  double centre(int bin) const { return lo + width * (bin + 0.5); }
};

bool histogram(const ImageVolume& image, double min_value, int bins, Histogram& h) {
  if (bins < 2 || bins > (1 << 20)) throw InvalidInputError("histogram_bins", "must be in 2..2^20");
  double lo, hi;
  if (!value_range(image, min_value, lo, hi) || !(hi > lo)) return false;
  h.lo = lo;
  h.width = (hi - lo) / bins;
  h.counts.assign(static_cast<std::size_t>(bins), 0.0);
  const double inv = 1.0 / h.width;
  for (float v : image.voxels)
    if (std::isfinite(v) && v >= min_value) {
      const int b = std::min(bins - 1, static_cast<int>((v - lo) * inv));
      h.counts[static_cast<std::size_t>(b)] += 1.0;
    }
  return true;
}

// Between-class variance maximisation over the bins of h into `classes` classes; returns the
// first bin of each upper class.
std::vector<int> otsu_bins(const Histogram& h, int classes) {
  const int n = static_cast<int>(h.counts.size());
  std::vector<double> w(n + 1, 0.0), m(n + 1, 0.0);  // prefix sums of counts and counts*centre
  for (int b = 0; b < n; ++b) {
    w[b + 1] = w[b] + h.counts[b];
    m[b + 1] = m[b] + h.counts[b] * h.centre(b);
  }
  // Score of class [a, b): m^2 / w (maximising sum of these = maximising between-class variance).
  auto score = [&](int a, int b) {
    const double ww = w[b] - w[a];
    return ww > 0 ? (m[b] - m[a]) * (m[b] - m[a]) / ww : 0.0;
  };
  double best = -1.0;
  std::vector<int> cut(classes - 1, 1);
  if (classes == 2) {
    for (int t = 1; t < n; ++t) {
      const double s = score(0, t) + score(t, n);
      if (s > best) best = s, cut = {t};
    }
  } else if (classes == 3) {
    for (int t1 = 1; t1 < n - 1; ++t1)
      for (int t2 = t1 + 1; t2 < n; ++t2) {
        const double s = score(0, t1) + score(t1, t2) + score(t2, n);
        if (s > best) best = s, cut = {t1, t2};
      }
  } else {
    for (int t1 = 1; t1 < n - 2; ++t1)
      for (int t2 = t1 + 1; t2 < n - 1; ++t2) {
        const double s12 = score(0, t1) + score(t1, t2);
        for (int t3 = t2 + 1; t3 < n; ++t3) {
          const double s = s12 + score(t2, t3) + score(t3, n);
          if (s > best) best = s, cut = {t1, t2, t3};
        }
      }
  }
  return cut;
}

// Separable box erosion/dilation along one axis, windows clipped at the grid border.
// near = a voxel equal to `target` lies within r along the axis; out = erode ? !near : near.
void axis_pass(const Mask& in, Mask& out, int axis, int r, bool erode) {
  const std::int64_t nx = in.dims[0], ny = in.dims[1], nz = in.dims[2];
  const std::uint8_t* src = in.voxels.data();
  std::uint8_t* dst = out.voxels.data();
  const bool target = !erode;  // erosion looks for zeros, dilation for ones
  constexpr std::int64_t kFar = std::numeric_limits<std::int32_t>::max() / 2;
  if (axis == 0) {
    parallel_for(ny * nz, [&](std::int64_t r0, std::int64_t r1) {
      for (std::int64_t row = r0; row < r1; ++row) {
        const std::uint8_t* a = src + row * nx;
        std::uint8_t* o = dst + row * nx;
        std::int64_t last = -kFar;
        for (std::int64_t x = 0; x < nx; ++x) {
          if ((a[x] != 0) == target) last = x;
          o[x] = (x - last <= r);
        }
        std::int64_t next = kFar;
        for (std::int64_t x = nx - 1; x >= 0; --x) {
          if ((a[x] != 0) == target) next = x;
          const bool near = o[x] || (next - x <= r);
          o[x] = static_cast<std::uint8_t>(erode ? !near : near);
        }
      }
    }, 64);
    return;
  }
  // Axes 1 and 2: many parallel lines at once (inner loop over contiguous i) for locality.
  const std::int64_t stride = axis == 1 ? nx : nx * ny;
  const std::int64_t length = axis == 1 ? ny : nz;
  const std::int64_t outer = axis == 1 ? nz : ny;
  const std::int64_t outer_step = axis == 1 ? nx * ny : nx;
  parallel_for(outer, [&](std::int64_t o0, std::int64_t o1) {
    std::vector<std::int64_t> mark(static_cast<std::size_t>(nx));
    for (std::int64_t o = o0; o < o1; ++o) {
      const std::int64_t base = o * outer_step;
      std::fill(mark.begin(), mark.end(), -kFar);
      for (std::int64_t x = 0; x < length; ++x) {
        const std::uint8_t* a = src + base + x * stride;
        std::uint8_t* d = dst + base + x * stride;
        for (std::int64_t i = 0; i < nx; ++i) {
          if ((a[i] != 0) == target) mark[i] = x;
          d[i] = (x - mark[i] <= r);
        }
      }
      std::fill(mark.begin(), mark.end(), kFar);
      for (std::int64_t x = length - 1; x >= 0; --x) {
        const std::uint8_t* a = src + base + x * stride;
        std::uint8_t* d = dst + base + x * stride;
        for (std::int64_t i = 0; i < nx; ++i) {
          if ((a[i] != 0) == target) mark[i] = x;
          const bool near = d[i] || (mark[i] - x <= r);
          d[i] = static_cast<std::uint8_t>(erode ? !near : near);
        }
      }
    }
  }, 1);
}

// Radius-1 pass along one axis: out = in & prev & next (erode) or in | prev | next (dilate),
// neighbours outside the grid ignored. Plain byte arithmetic over rows, which vectorises.
void axis_pass1(const Mask& in, Mask& out, int axis, bool erode) {
  const std::int64_t nx = in.dims[0], ny = in.dims[1], nz = in.dims[2];
  const std::uint8_t* src = in.voxels.data();
  std::uint8_t* dst = out.voxels.data();
  const std::int64_t stride = axis == 0 ? 1 : (axis == 1 ? nx : nx * ny);
  const std::int64_t length = in.dims[axis];
  parallel_for(nz, [&](std::int64_t k0, std::int64_t k1) {
    for (std::int64_t k = k0; k < k1; ++k)
      for (std::int64_t j = 0; j < ny; ++j) {
        const std::int64_t row = (k * ny + j) * nx;
        const std::uint8_t* a = src + row;
        std::uint8_t* o = dst + row;
        const std::int64_t pos = axis == 0 ? 0 : (axis == 1 ? j : k);  // this row's place on the axis
        if (axis == 0) {
          if (nx == 1) {
            o[0] = a[0];
            continue;
          }
          if (erode) {
            o[0] = a[0] & a[1];
            for (std::int64_t i = 1; i + 1 < nx; ++i) o[i] = a[i - 1] & a[i] & a[i + 1];
            o[nx - 1] = a[nx - 2] & a[nx - 1];
          } else {
            o[0] = a[0] | a[1];
            for (std::int64_t i = 1; i + 1 < nx; ++i) o[i] = a[i - 1] | a[i] | a[i + 1];
            o[nx - 1] = a[nx - 2] | a[nx - 1];
          }
          continue;
        }
        const std::uint8_t* prev = pos > 0 ? a - stride : a;  // clipped: the row itself
        const std::uint8_t* next = pos + 1 < length ? a + stride : a;
        if (erode)
          for (std::int64_t i = 0; i < nx; ++i) o[i] = prev[i] & a[i] & next[i];
        else
          for (std::int64_t i = 0; i < nx; ++i) o[i] = prev[i] | a[i] | next[i];
      }
  });
}

Mask box_filter(const Mask& mask, const Index3& radius_vox, bool erode) {
  check_volume(mask, "mask");
  for (auto r : radius_vox)
    if (r < 0 || r > 1000) throw InvalidInputError("radius_vox", "must be in 0..1000");
  Mask a = mask;
  Mask b;
  for (int axis = 0; axis < 3; ++axis) {
    const auto r = radius_vox[axis];
    if (mask.dims[axis] == 1 || r == 0) continue;
    if (b.voxels.size() != a.voxels.size()) b = mask.same_grid<std::uint8_t>(0);
    // A radius-r box is r radius-1 boxes in a row; cheaper than the general pass for small r.
    if (r <= 3) {
      for (std::int64_t n = 0; n < r; ++n) {
        axis_pass1(a, b, axis, erode);
        std::swap(a, b);
      }
    } else {
      axis_pass(a, b, axis, static_cast<int>(r), erode);
      std::swap(a, b);
    }
  }
  return a;
}
Mask box_filter(const Mask& mask, int radius_vox, bool erode) {
  if (radius_vox < 0 || radius_vox > 1000) throw InvalidInputError("radius_vox", "must be in 0..1000");
  return box_filter(mask, Index3{radius_vox, radius_vox, radius_vox}, erode);
}

// Bounding box (inclusive) of set voxels; false when none.
bool mask_bounds(const Mask& m, Index3& lo, Index3& hi) {
  lo = {m.dims[0], m.dims[1], m.dims[2]};
  hi = {-1, -1, -1};
  std::vector<Index3> los, his;
  const std::int64_t nx = m.dims[0], ny = m.dims[1];
  for (std::int64_t k = 0; k < m.dims[2]; ++k)
    for (std::int64_t j = 0; j < ny; ++j) {
      const std::uint8_t* row = m.voxels.data() + (k * ny + j) * nx;
      const std::uint8_t* first = std::find_if(row, row + nx, [](std::uint8_t v) { return v != 0; });
      if (first == row + nx) continue;
      const std::uint8_t* last = row + nx - 1;
      while (*last == 0) --last;
      lo = {std::min(lo[0], std::int64_t(first - row)), std::min(lo[1], j), std::min(lo[2], k)};
      hi = {std::max(hi[0], std::int64_t(last - row)), std::max(hi[1], j), std::max(hi[2], k)};
    }
  return hi[0] >= 0;
}

// Mean and standard deviation of the finite voxels within radius_mm of a world point.
bool neighbourhood_stats(const ImageVolume& image, const Eigen::Vector3d& p_mm, double radius_mm, double& mean,
                         double& sd, std::size_t& count) {
  const Eigen::Vector3d c = image.world_to_index(p_mm);
  const Eigen::Matrix3d lin = image.index_to_world_linear();
  std::int64_t lo[3], hi[3];
  for (int a = 0; a < 3; ++a) {
    const double reach = radius_mm / image.spacing_mm[a] + 1.0;
    lo[a] = std::max<std::int64_t>(0, static_cast<std::int64_t>(std::floor(c[a] - reach)));
    hi[a] = std::min<std::int64_t>(image.dims[a] - 1, static_cast<std::int64_t>(std::ceil(c[a] + reach)));
  }
  double s = 0, s2 = 0;
  count = 0;
  for (std::int64_t k = lo[2]; k <= hi[2]; ++k)
    for (std::int64_t j = lo[1]; j <= hi[1]; ++j)
      for (std::int64_t i = lo[0]; i <= hi[0]; ++i) {
        const Eigen::Vector3d d = lin * (Eigen::Vector3d(double(i), double(j), double(k)) - c);
        if (d.norm() > radius_mm) continue;
        const float v = image.at(i, j, k);
        if (!std::isfinite(v)) continue;
        s += v;
        s2 += double(v) * v;
        ++count;
      }
  if (count == 0) return false;
  mean = s / count;
  sd = std::sqrt(std::max(0.0, s2 / count - mean * mean));
  return true;
}

bool in_window(float v, double low, double high) { return v >= low && v <= high; }

}  // namespace

std::string to_string(AutoWindow method) {
  switch (method) {
    case AutoWindow::MultiOtsu: return "multi-otsu";
    case AutoWindow::UpperOtsu: return "upper-otsu";
    case AutoWindow::Otsu: return "otsu";
    case AutoWindow::SeedStatistics: return "seed-statistics";
  }
  return "unknown";
}

double otsu_threshold(const ImageVolume& image, double min_value, int bins) {
  check_volume(image, "image");
  Histogram h;
  if (!histogram(image, min_value, bins, h)) {
    double lo, hi;
    return value_range(image, min_value, lo, hi) ? lo : min_value;
  }
  return h.edge(otsu_bins(h, 2)[0]);
}

std::vector<double> multi_otsu_thresholds(const ImageVolume& image, int classes, double min_value, int bins) {
  check_volume(image, "image");
  if (classes < 2 || classes > 4) throw InvalidInputError("classes", "must be 2, 3 or 4");
  Histogram h;
  if (!histogram(image, min_value, bins, h)) {
    double lo, hi;
    const double v = value_range(image, min_value, lo, hi) ? lo : min_value;
    return std::vector<double>(static_cast<std::size_t>(classes - 1), v);
  }
  std::vector<double> out;
  for (int b : otsu_bins(h, classes)) out.push_back(h.edge(b));
  return out;
}

Mask threshold(const ImageVolume& image, double low, double high) {
  check_volume(image, "image");
  Mask m = image.same_grid<std::uint8_t>(0);
  const float* src = image.voxels.data();
  std::uint8_t* dst = m.voxels.data();
  parallel_for(static_cast<std::int64_t>(image.voxels.size()), [&](std::int64_t b, std::int64_t e) {
    for (std::int64_t n = b; n < e; ++n) dst[n] = in_window(src[n], low, high);
  }, 1 << 20);
  return m;
}

Components connected_components(const Mask& mask, int connectivity) {
  check_volume(mask, "mask");
  check_connectivity(connectivity);
  Components c;
  c.labels = mask.same_grid<std::uint32_t>(0);
  c.sizes.assign(1, 0);
  c.first_voxel.assign(1, 0);
  const Neighbours nb(mask.dims, connectivity);
  const std::uint8_t* m = mask.voxels.data();
  std::uint32_t* lab = c.labels.voxels.data();
  FlatQueue q;
  for (std::size_t start = 0; start < mask.voxels.size(); ++start) {
    if (!m[start] || lab[start]) continue;
    if (c.sizes.size() >= std::numeric_limits<std::uint32_t>::max())
      throw InvalidInputError("mask", "too many components for 32-bit labels");
    const auto label = static_cast<std::uint32_t>(c.sizes.size());
    std::size_t size = 0;
    lab[start] = label;
    q.clear();
    q.push(start);
    while (!q.empty()) {
      const std::size_t v = q.pop();
      ++size;
      nb.visit(v, [&](std::size_t n) {
        if (m[n] && !lab[n]) {
          lab[n] = label;
          q.push(n);
        }
      });
    }
    c.sizes.push_back(size);
    c.first_voxel.push_back(start);
  }
  return c;
}

Mask remove_small_components(const Mask& mask, std::size_t min_voxels, int connectivity) {
  const Components c = connected_components(mask, connectivity);
  Mask out = mask.same_grid<std::uint8_t>(0);
  for (std::size_t n = 0; n < out.voxels.size(); ++n) {
    const std::uint32_t l = c.labels.voxels[n];
    out.voxels[n] = l != 0 && c.sizes[l] >= min_voxels;
  }
  return out;
}

Mask largest_component(const Mask& mask, int connectivity) {
  const Components c = connected_components(mask, connectivity);
  Mask out = mask.same_grid<std::uint8_t>(0);
  if (c.count() == 0) return out;
  const auto best = static_cast<std::uint32_t>(std::max_element(c.sizes.begin() + 1, c.sizes.end()) - c.sizes.begin());
  for (std::size_t n = 0; n < out.voxels.size(); ++n) out.voxels[n] = c.labels.voxels[n] == best;
  return out;
}

Mask region_grow(const Mask& mask, const Index3& seed, int connectivity) {
  check_volume(mask, "mask");
  check_connectivity(connectivity);
  if (!mask.contains(seed[0], seed[1], seed[2])) throw InvalidInputError("seed", "voxel outside the grid");
  Mask out = mask.same_grid<std::uint8_t>(0);
  const std::size_t s = mask.linear_index(seed[0], seed[1], seed[2]);
  if (!mask.voxels[s]) return out;
  const Neighbours nb(mask.dims, connectivity);
  const std::uint8_t* m = mask.voxels.data();
  std::uint8_t* o = out.voxels.data();
  FlatQueue q;
  o[s] = 1;
  q.push(s);
  while (!q.empty()) {
    nb.visit(q.pop(), [&](std::size_t n) {
      if (m[n] && !o[n]) {
        o[n] = 1;
        q.push(n);
      }
    });
  }
  return out;
}

Mask fill_holes(const Mask& mask) {
  check_volume(mask, "mask");
  Mask out = mask;
  Index3 lo, hi;
  if (!mask_bounds(mask, lo, hi)) return out;
  // Work in the mask's box grown by one voxel: everything beyond is background reachable from
  // the border, so the box's own border background seeds the outside.
  for (int a = 0; a < 3; ++a) {
    lo[a] = std::max<std::int64_t>(0, lo[a] - 1);
    hi[a] = std::min<std::int64_t>(mask.dims[a] - 1, hi[a] + 1);
  }
  const Index3 sub{hi[0] - lo[0] + 1, hi[1] - lo[1] + 1, hi[2] - lo[2] + 1};
  // state: 0 background not (yet) reached, 1 foreground, 2 background reached from outside.
  Mask state;
  state.dims = sub;
  state.voxels.resize(state.voxel_count());
  for (std::int64_t k = 0; k < sub[2]; ++k)
    for (std::int64_t j = 0; j < sub[1]; ++j) {
      const std::uint8_t* src = mask.voxels.data() + mask.linear_index(lo[0], lo[1] + j, lo[2] + k);
      std::uint8_t* dst = state.voxels.data() + state.linear_index(0, j, k);
      const bool border_jk = j == 0 || k == 0 || j == sub[1] - 1 || k == sub[2] - 1;
      for (std::int64_t i = 0; i < sub[0]; ++i) {
        const bool border = border_jk || i == 0 || i == sub[0] - 1;
        dst[i] = src[i] ? 1 : (border ? 2 : 0);
      }
    }
  // Vincent's hybrid reconstruction: a forward and a backward raster sweep propagate most of
  // the outside, then a FIFO finishes the voxels the sweeps could not reach (6-connected).
  const std::int64_t nx = sub[0], ny = sub[1], nz = sub[2];
  const std::int64_t sy = nx, sz = nx * ny;
  std::uint8_t* s = state.voxels.data();
  for (std::int64_t k = 0; k < nz; ++k)
    for (std::int64_t j = 0; j < ny; ++j)
      for (std::int64_t i = 0; i < nx; ++i) {
        const std::int64_t n = i + j * sy + k * sz;
        if (s[n] != 0) continue;
        if ((i > 0 && s[n - 1] == 2) || (j > 0 && s[n - sy] == 2) || (k > 0 && s[n - sz] == 2)) s[n] = 2;
      }
  FlatQueue q;
  for (std::int64_t k = nz - 1; k >= 0; --k)
    for (std::int64_t j = ny - 1; j >= 0; --j)
      for (std::int64_t i = nx - 1; i >= 0; --i) {
        const std::int64_t n = i + j * sy + k * sz;
        if (s[n] == 0 && ((i + 1 < nx && s[n + 1] == 2) || (j + 1 < ny && s[n + sy] == 2) ||
                          (k + 1 < nz && s[n + sz] == 2)))
          s[n] = 2;
        if (s[n] != 2) continue;
        // An unreached neighbour this sweep has already passed can only be reached via the queue.
        if ((i + 1 < nx && s[n + 1] == 0) || (j + 1 < ny && s[n + sy] == 0) || (k + 1 < nz && s[n + sz] == 0))
          q.push(static_cast<std::size_t>(n));
      }
  const Neighbours nb(sub, 6);
  while (!q.empty()) {
    nb.visit(q.pop(), [&](std::size_t n) {
      if (s[n] == 0) {
        s[n] = 2;
        q.push(n);
      }
    });
  }
  for (std::int64_t k = 0; k < nz; ++k)
    for (std::int64_t j = 0; j < ny; ++j) {
      const std::uint8_t* src = s + j * sy + k * sz;
      std::uint8_t* dst = out.voxels.data() + out.linear_index(lo[0], lo[1] + j, lo[2] + k);
      for (std::int64_t i = 0; i < nx; ++i) dst[i] = src[i] != 2;
    }
  return out;
}

Mask fill_holes_slicewise(const Mask& mask, int axis) {
  check_volume(mask, "mask");
  if (axis < 0 || axis > 2) throw InvalidInputError("axis", "must be 0, 1 or 2");
  Mask out = mask;
  const int u = axis == 0 ? 1 : 0, w = axis == 2 ? 1 : 2;  // in-plane axes
  const std::int64_t nu = mask.dims[u], nw = mask.dims[w];
  parallel_for(mask.dims[axis], [&](std::int64_t s0, std::int64_t s1) {
    std::vector<std::uint8_t> st(static_cast<std::size_t>(nu * nw));
    std::vector<std::int64_t> stack;
    for (std::int64_t s = s0; s < s1; ++s) {
      auto idx = [&](std::int64_t a, std::int64_t b) {
        Index3 p{};
        p[axis] = s;
        p[u] = a;
        p[w] = b;
        return mask.linear_index(p[0], p[1], p[2]);
      };
      for (std::int64_t b = 0; b < nw; ++b)
        for (std::int64_t a = 0; a < nu; ++a) st[a + b * nu] = mask.voxels[idx(a, b)] ? 1 : 0;
      stack.clear();
      auto seed = [&](std::int64_t a, std::int64_t b) {
        auto& v = st[a + b * nu];
        if (v == 0) v = 2, stack.push_back(a + b * nu);
      };
      for (std::int64_t a = 0; a < nu; ++a) seed(a, 0), seed(a, nw - 1);
      for (std::int64_t b = 0; b < nw; ++b) seed(0, b), seed(nu - 1, b);
      while (!stack.empty()) {
        const std::int64_t n = stack.back();
        stack.pop_back();
        const std::int64_t a = n % nu, b = n / nu;
        if (a > 0) seed(a - 1, b);
        if (a + 1 < nu) seed(a + 1, b);
        if (b > 0) seed(a, b - 1);
        if (b + 1 < nw) seed(a, b + 1);
      }
      for (std::int64_t b = 0; b < nw; ++b)
        for (std::int64_t a = 0; a < nu; ++a)
          if (st[a + b * nu] == 0) out.voxels[idx(a, b)] = 1;
    }
  });
  return out;
}

Mask erode(const Mask& mask, int radius_vox) { return box_filter(mask, radius_vox, true); }
Mask dilate(const Mask& mask, int radius_vox) { return box_filter(mask, radius_vox, false); }
Mask opening(const Mask& mask, int radius_vox) { return dilate(erode(mask, radius_vox), radius_vox); }
Mask closing(const Mask& mask, int radius_vox) { return erode(dilate(mask, radius_vox), radius_vox); }

Mask mask_from_labels(const ImageVolume& image, const LabelMaskOptions& options) {
  check_volume(image, "image");
  if (options.rule == LabelMaskOptions::Rule::Labels && options.labels.empty())
    throw InvalidInputError("labels", "no label values given");
  Mask m = image.same_grid<std::uint8_t>(0);
  for (std::size_t n = 0; n < image.voxels.size(); ++n) {
    const float v = image.voxels[n];
    if (!std::isfinite(v)) continue;
    switch (options.rule) {
      case LabelMaskOptions::Rule::AnyNonzero: m.voxels[n] = v != 0.0f; break;
      case LabelMaskOptions::Rule::NegativeInside: m.voxels[n] = v < options.level; break;
      case LabelMaskOptions::Rule::Labels: {
        const double r = std::round(double(v));
        m.voxels[n] = std::any_of(options.labels.begin(), options.labels.end(), [&](int l) { return double(l) == r; });
        break;
      }
    }
  }
  return m;
}

std::vector<WindowChoice> candidate_windows(const ImageVolume& image, const SegmentationOptions& options) {
  check_volume(image, "image");
  if (options.window_low || options.window_high) {
    WindowChoice w;
    w.low = options.window_low.value_or(-kInf);
    w.high = options.window_high.value_or(kInf);
    if (std::isnan(w.low)) throw InvalidInputError("window_low", "is NaN");
    if (std::isnan(w.high)) throw InvalidInputError("window_high", "is NaN");
    if (w.low > w.high) throw InvalidInputError("window_low", "is above window_high");
    w.method = "given";
    return {w};
  }
  const int bins = options.histogram_bins;
  switch (options.auto_window) {
    case AutoWindow::Otsu:
      return {{otsu_threshold(image, -kInf, bins), kInf, to_string(AutoWindow::Otsu)}};
    case AutoWindow::UpperOtsu: {
      const double t1 = otsu_threshold(image, -kInf, bins);
      return {{otsu_threshold(image, t1, bins), kInf, to_string(AutoWindow::UpperOtsu)}};
    }
    case AutoWindow::SeedStatistics:
      if (options.seed_mm) {
        if (!options.seed_mm->allFinite()) throw InvalidInputError("seed", "is not finite");
        if (!(options.seed_radius_mm > 0)) throw InvalidInputError("seed_radius_mm", "must be positive");
        if (!(options.seed_sigma_k > 0)) throw InvalidInputError("seed_sigma_k", "must be positive");
        double mean = 0, sd = 0;
        std::size_t count = 0;
        if (neighbourhood_stats(image, *options.seed_mm, options.seed_radius_mm, mean, sd, count))
          return {{mean - options.seed_sigma_k * sd, mean + options.seed_sigma_k * sd,
                   to_string(AutoWindow::SeedStatistics)}};
      }
      [[fallthrough]];
    case AutoWindow::MultiOtsu: {
      // Histogram bins cost O(bins^2) here; 128 resolves the classes well enough.
      const auto t = multi_otsu_thresholds(image, 3, -kInf, std::min(options.histogram_bins, 128));
      const std::string m = to_string(AutoWindow::MultiOtsu);
      // The middle class's upper bound excludes the bright class's first value.
      return {{t[0], std::nextafter(t[1], -kInf), m}, {t[1], kInf, m}};
    }
  }
  return {};
}

namespace {

// A selected lumen component and the window it came from.
struct Pick {
  Mask mask;
  WindowChoice window;
  std::size_t voxels = 0;
  double tubularity = 0.0;
  std::size_t candidates = 0;
};

// Exposed faces (S) and voxels (V) of each component.
std::vector<double> exposed_faces(const Components& c) {
  std::vector<double> faces(c.sizes.size(), 0.0);
  const auto& lab = c.labels;
  const std::int64_t nx = lab.dims[0], ny = lab.dims[1], nz = lab.dims[2];
  const std::uint32_t* l = lab.voxels.data();
  for (std::int64_t k = 0; k < nz; ++k)
    for (std::int64_t j = 0; j < ny; ++j) {
      const std::size_t row = static_cast<std::size_t>((k * ny + j) * nx);
      for (std::int64_t i = 0; i < nx; ++i) {
        const std::size_t n = row + static_cast<std::size_t>(i);
        const std::uint32_t v = l[n];
        if (!v) continue;
        int f = 0;
        f += i == 0 || l[n - 1] != v;
        f += i + 1 == nx || l[n + 1] != v;
        f += j == 0 || l[n - nx] != v;
        f += j + 1 == ny || l[n + nx] != v;
        f += k == 0 || l[n - nx * ny] != v;
        f += k + 1 == nz || l[n + nx * ny] != v;
        faces[v] += f;
      }
    }
  return faces;
}

struct Candidate {
  std::size_t window = 0;
  std::size_t first_voxel = 0;
  std::size_t voxels = 0;
  double tubularity = 0.0;
};

// Seed-free choice over the candidate windows (see segment_lumen's doc).
Pick pick_tubular(const ImageVolume& image, const std::vector<WindowChoice>& windows, const SegmentationOptions& o) {
  const double max_voxels = o.max_component_fraction * static_cast<double>(image.voxel_count());
  std::vector<Candidate> all;
  std::vector<Mask> opened(windows.size());  // 1 byte/voxel each; labels would be 4
  for (std::size_t w = 0; w < windows.size(); ++w) {
    const Mask win = threshold(image, windows[w].low, windows[w].high);
    opened[w] = o.opening_radius_vox > 0 ? opening(win, o.opening_radius_vox) : win;
    const Components c = connected_components(opened[w], o.connectivity);
    const std::vector<double> faces = exposed_faces(c);
    for (std::uint32_t l = 1; l < c.sizes.size(); ++l) {
      const double v = static_cast<double>(c.sizes[l]);
      if (v > max_voxels) continue;
      all.push_back({w, c.first_voxel[l], c.sizes[l], faces[l] * faces[l] * faces[l] / (v * v)});
    }
  }
  Pick pick;
  if (all.empty()) {
    pick.mask = image.same_grid<std::uint8_t>(0);
    pick.window = windows.front();
    return pick;
  }
  std::size_t largest = 0;
  for (const auto& c : all) largest = std::max(largest, c.voxels);
  const Candidate* best = nullptr;
  for (const auto& c : all) {
    if (static_cast<double>(c.voxels) < 0.2 * static_cast<double>(largest)) continue;
    ++pick.candidates;
    if (!best || c.tubularity > best->tubularity) best = &c;
  }
  const Mask& m = opened[best->window];
  const Index3 start{static_cast<std::int64_t>(best->first_voxel % static_cast<std::size_t>(m.dims[0])),
                     static_cast<std::int64_t>((best->first_voxel / static_cast<std::size_t>(m.dims[0])) %
                                               static_cast<std::size_t>(m.dims[1])),
                     static_cast<std::int64_t>(best->first_voxel / (static_cast<std::size_t>(m.dims[0]) *
                                                                    static_cast<std::size_t>(m.dims[1])))};
  pick.mask = region_grow(m, start, o.connectivity);
  if (o.min_component_voxels > 0) {
    const Mask extra = remove_small_components(m, o.min_component_voxels, o.connectivity);
    for (std::size_t n = 0; n < pick.mask.voxels.size(); ++n) pick.mask.voxels[n] |= extra.voxels[n];
  }
  pick.window = windows[best->window];
  pick.voxels = best->voxels;
  pick.tubularity = best->tubularity;
  return pick;
}

// The component of `window` (opened) containing the seed voxel or its nearest window voxel.
std::optional<Index3> nearest_set(const Mask& m, const Index3& c, int reach) {
  std::optional<Index3> best;
  std::int64_t best_d = std::numeric_limits<std::int64_t>::max();
  for (std::int64_t dk = -reach; dk <= reach; ++dk)
    for (std::int64_t dj = -reach; dj <= reach; ++dj)
      for (std::int64_t di = -reach; di <= reach; ++di) {
        const Index3 p{c[0] + di, c[1] + dj, c[2] + dk};
        if (!m.contains(p[0], p[1], p[2]) || !m.at(p[0], p[1], p[2])) continue;
        const std::int64_t d = di * di + dj * dj + dk * dk;
        if (d < best_d) best_d = d, best = p;
      }
  return best;
}

Mask grow_from_seed(const ImageVolume& image, const WindowChoice& w, const Index3& seed, const SegmentationOptions& o,
                    Index3& used) {
  const Mask win = threshold(image, w.low, w.high);
  const auto in_window = nearest_set(win, seed, 1);
  if (!in_window) {
    const float v = image.at(seed[0], seed[1], seed[2]);
    throw InvalidInputError("seed", "voxel value " + std::to_string(v) + " and its neighbours are outside the window [" +
                                        std::to_string(w.low) + ", " + std::to_string(w.high) + "]");
  }
  if (o.opening_radius_vox > 0) {
    const Mask opened = opening(win, o.opening_radius_vox);
    // The opening may have removed the seed's voxel (a thin vessel): grow in the raw window then.
    if (const auto start = nearest_set(opened, seed, o.opening_radius_vox + 1)) {
      used = *start;
      return region_grow(opened, *start, o.connectivity);
    }
  }
  used = *in_window;
  return region_grow(win, *in_window, o.connectivity);
}

double median_of(std::vector<float>& v) {
  if (v.empty()) return std::numeric_limits<double>::quiet_NaN();
  auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

// Midpoint between the lumen's median (its interior, one voxel in) and the median of a shell
// around it: the 50% partial-volume level.
std::optional<double> refined_low(const ImageVolume& image, const Mask& lumen) {
  // The shell lies 1.5-3 mm outside, beyond the partial-volume blur of the wall (and at
  // least 1-3 voxels out on coarse grids).
  auto radius = [&](double mm, std::int64_t at_least) {
    Index3 r{};
    for (int a = 0; a < 3; ++a)
      r[a] = std::min<std::int64_t>(100, std::max(at_least, static_cast<std::int64_t>(std::ceil(mm / image.spacing_mm[a]))));
    return r;
  };
  const Mask inner = erode(lumen, 1);
  const Mask near = box_filter(lumen, radius(1.5, 1), false), far = box_filter(lumen, radius(3.0, 3), false);
  std::vector<float> in_values, in_all, ring;
  for (std::size_t n = 0; n < lumen.voxels.size(); ++n) {
    const float v = image.voxels[n];
    if (!std::isfinite(v)) continue;
    if (inner.voxels[n]) in_values.push_back(v);
    if (lumen.voxels[n]) in_all.push_back(v);
    if (far.voxels[n] && !near.voxels[n]) ring.push_back(v);
  }
  if (in_values.size() < 27) in_values = std::move(in_all);
  if (in_values.empty() || ring.empty()) return std::nullopt;
  const double inside = median_of(in_values), outside = median_of(ring);
  if (!(inside > outside)) return std::nullopt;  // not a bright lumen: keep the window
  return 0.5 * (inside + outside);
}

}  // namespace

SegmentationResult segment_lumen(const ImageVolume& image, const SegmentationOptions& options) {
  check_volume(image, "image");
  check_connectivity(options.connectivity);
  if (options.opening_radius_vox < 0 || options.opening_radius_vox > 100)
    throw InvalidInputError("opening_radius_vox", "must be in 0..100");
  if (options.closing_radius_vox < 0 || options.closing_radius_vox > 100)
    throw InvalidInputError("closing_radius_vox", "must be in 0..100");
  if (!(options.max_component_fraction > 0.0) || options.max_component_fraction > 1.0)
    throw InvalidInputError("max_component_fraction", "must be in (0, 1]");
  std::optional<Index3> seed_voxel;
  if (options.seed_mm) {
    if (!options.seed_mm->allFinite()) throw InvalidInputError("seed", "is not finite");
    const Index3 v = image.nearest_voxel(*options.seed_mm);
    if (!image.contains(v[0], v[1], v[2]))
      throw InvalidInputError("seed", "point lies outside the image grid");
    seed_voxel = v;
  }
  const std::vector<WindowChoice> windows = candidate_windows(image, options);
  const bool automatic = windows.front().method != "given";

  SegmentationResult res;
  WindowChoice used = windows.front();
  Mask lumen;
  if (seed_voxel) {
    // The candidate window holding the seed's value (automatic windows do not overlap).
    const float sv = image.at((*seed_voxel)[0], (*seed_voxel)[1], (*seed_voxel)[2]);
    for (const auto& w : windows)
      if (in_window(sv, w.low, w.high)) used = w;
    if (automatic && !in_window(sv, used.low, used.high)) used = windows.back();  // brightest candidate
    Index3 start{};
    lumen = grow_from_seed(image, used, *seed_voxel, options, start);
    res.seed_voxel = start;
  } else {
    Pick pick = pick_tubular(image, windows, options);
    lumen = std::move(pick.mask);
    used = pick.window;
    res.components_in_window = pick.candidates;
    res.tubularity = pick.tubularity;
  }

  if (automatic && options.refine_window && count_inside(lumen) > 0) {
    if (const auto low = refined_low(image, lumen); low && *low < used.high) {
      WindowChoice refined = used;
      refined.low = *low;
      Mask again;
      if (seed_voxel) {
        Index3 start{};
        try {
          again = grow_from_seed(image, refined, *seed_voxel, options, start);
          res.seed_voxel = start;
        } catch (const InvalidInputError&) {
          again = Mask{};  // the seed fell out of the refined window: keep the first result
        }
      } else {
        // Keep the identity of the chosen component: the refined window's component that
        // overlaps it most.
        const Mask win = threshold(image, refined.low, refined.high);
        const Components c = connected_components(
            options.opening_radius_vox > 0 ? opening(win, options.opening_radius_vox) : win, options.connectivity);
        std::vector<std::size_t> overlap(c.sizes.size(), 0);
        for (std::size_t n = 0; n < lumen.voxels.size(); ++n)
          if (lumen.voxels[n]) ++overlap[c.labels.voxels[n]];
        overlap[0] = 0;
        const auto best = static_cast<std::uint32_t>(std::max_element(overlap.begin(), overlap.end()) - overlap.begin());
        const double max_voxels = options.max_component_fraction * static_cast<double>(image.voxel_count());
        if (best != 0 && static_cast<double>(c.sizes[best]) <= max_voxels) {
          again = image.same_grid<std::uint8_t>(0);
          for (std::size_t n = 0; n < again.voxels.size(); ++n) again.voxels[n] = c.labels.voxels[n] == best;
        }
      }
      if (count_inside(again) > 0) {
        lumen = std::move(again);
        used = refined;
        res.window_refined = true;
      }
    }
  }
  res.window_low = used.low;
  res.window_high = used.high;
  res.window_method = used.method;

  if (options.closing_radius_vox > 0) lumen = closing(lumen, options.closing_radius_vox);
  if (options.fill_holes) lumen = fill_holes(lumen);
  if (options.fill_holes_slicewise) lumen = fill_holes_slicewise(lumen, 2);
  res.voxels = count_inside(lumen);
  res.volume_mm3 = static_cast<double>(res.voxels) * image.voxel_volume_mm3();
  res.mask = std::move(lumen);
  return res;
}

}  // namespace gwsim::segmentation
