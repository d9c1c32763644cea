// The GL collision backend (paper section 1.3) against exact references written here:
// separating-axis prism/triangle for the segment's view volume, slab-clip + disk distance for
// its cylinder. Thousands of random segments around tube meshes.
#include "../../navigation/src/gl_collision.h"

#include <gwsim/core/error.h>
#include <gwsim/render/gl_context.h>

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <iostream>
#include <random>

namespace {

using gwsim::navigation::SegmentVolume;
using Vec3 = Eigen::Vector3d;
using Vec2 = Eigen::Vector2d;
constexpr double kPi = 3.14159265358979323846;

#define GWSIM_REQUIRE_GL()                                                                          \
  do {                                                                                              \
    std::string why;                                                                                \
    if (!gwsim::render::gl_available(&why)) GTEST_SKIP() << "no headless OpenGL 4.5 context: " << why; \
  } while (0)

// A tube swept along a circular arc of radius `bend` in the xy-plane (bend = 0: straight along
// +z of length `arc`), `sides` vertices per ring, `rings` + 1 rings, open ends.
gwsim::TriangleMesh tube_mesh(double bend, double radius, double arc, int sides, int rings) {
  gwsim::TriangleMesh m;
  for (int i = 0; i <= rings; ++i) {
    const double s = arc * i / rings;
    for (int k = 0; k < sides; ++k) {
      const double phi = 2 * kPi * k / sides;
      if (bend > 0) {
        const double rr = bend + radius * std::cos(phi);
        m.vertices.emplace_back(rr * std::cos(s), rr * std::sin(s), radius * std::sin(phi));
      } else {
        m.vertices.emplace_back(radius * std::cos(phi), radius * std::sin(phi), s);
      }
    }
  }
  for (int i = 0; i < rings; ++i) {
    for (int k = 0; k < sides; ++k) {
      const int a = i * sides + k, b = i * sides + (k + 1) % sides;
      m.faces.push_back({a, b, a + sides});
      m.faces.push_back({b, b + sides, a + sides});
    }
  }
  return m;
}

// The prism's roll about the axis, as documented in gl_collision.h.
void prism_basis(const Vec3& axis, Vec3& e1, Vec3& e2) {
  const Vec3 a = std::abs(axis.x()) < 0.9 ? Vec3::UnitX() : Vec3::UnitY();
  e1 = axis.cross(a).normalized();
  e2 = axis.cross(e1);
}

// Exact: does the triangle meet the square prism |x|,|y| <= r + delta, z in [-delta, L + delta]
// (separating axis theorem, 13 axes)?
bool prism_hits(const SegmentVolume& s, const Vec3* tri, double delta) {
  const Vec3 d = s.end_mm - s.start_mm;
  const double len = d.norm();
  const Vec3 axis = d / len;
  Vec3 e1, e2;
  prism_basis(axis, e1, e2);
  const Vec3 c = 0.5 * (s.start_mm + s.end_mm);
  const Vec3 h(s.radius_mm + delta, s.radius_mm + delta, 0.5 * len + delta);
  Vec3 v[3];
  for (int i = 0; i < 3; ++i) {
    const Vec3 p = tri[i] - c;
    v[i] = Vec3(p.dot(e1), p.dot(e2), p.dot(axis));
  }
  const Vec3 edges[3] = {v[1] - v[0], v[2] - v[1], v[0] - v[2]};
  std::array<Vec3, 13> axes;
  axes[0] = Vec3::UnitX();
  axes[1] = Vec3::UnitY();
  axes[2] = Vec3::UnitZ();
  axes[3] = edges[0].cross(edges[1]);
  for (int e = 0; e < 3; ++e) {
    for (int k = 0; k < 3; ++k) axes[4 + 3 * e + k] = Vec3::Unit(k).cross(edges[e]);
  }
  for (const auto& a : axes) {
    if (a.squaredNorm() < 1e-24) continue;
    const double p0 = a.dot(v[0]), p1 = a.dot(v[1]), p2 = a.dot(v[2]);
    const double rad = h.x() * std::abs(a.x()) + h.y() * std::abs(a.y()) + h.z() * std::abs(a.z());
    if (std::min({p0, p1, p2}) > rad || std::max({p0, p1, p2}) < -rad) return false;
  }
  return true;
}

// The triangle clipped to the slab z in [-delta, L + delta] (prism frame), projected across:
// a convex polygon in (e1, e2) coordinates.
std::vector<Vec2> slab_polygon(const SegmentVolume& s, const Vec3* tri, double delta) {
  const Vec3 d = s.end_mm - s.start_mm;
  const double len = d.norm();
  const Vec3 axis = d / len;
  Vec3 e1, e2;
  prism_basis(axis, e1, e2);
  std::vector<Vec3> poly;
  for (int i = 0; i < 3; ++i) {
    const Vec3 p = tri[i] - s.start_mm;
    poly.emplace_back(p.dot(e1), p.dot(e2), p.dot(axis));
  }
  auto clip = [](const std::vector<Vec3>& in, double sign, double bound) {
    std::vector<Vec3> out;
    for (std::size_t i = 0; i < in.size(); ++i) {
      const Vec3& p = in[i];
      const Vec3& q = in[(i + 1) % in.size()];
      const double dp = sign * (bound - p.z()), dq = sign * (bound - q.z());
      if (dp >= 0) out.push_back(p);
      if ((dp >= 0) != (dq >= 0)) out.push_back(p + (q - p) * (dp / (dp - dq)));
    }
    return out;
  };
  poly = clip(poly, -1.0, -delta);       // z >= -delta
  poly = clip(poly, 1.0, len + delta);   // z <= L + delta
  std::vector<Vec2> out;
  for (const auto& p : poly) out.emplace_back(p.x(), p.y());
  return out;
}

double point_segment_distance(const Vec2& p, const Vec2& a, const Vec2& b) {
  const Vec2 ab = b - a;
  const double t = ab.squaredNorm() > 0 ? std::clamp((p - a).dot(ab) / ab.squaredNorm(), 0.0, 1.0) : 0.0;
  return (a + t * ab - p).norm();
}

bool inside_convex(const std::vector<Vec2>& poly, const Vec2& p) {
  if (poly.size() < 3) return false;
  int sign = 0;
  for (std::size_t i = 0; i < poly.size(); ++i) {
    const Vec2 a = poly[i], b = poly[(i + 1) % poly.size()];
    const double cr = (b - a).x() * (p - a).y() - (b - a).y() * (p - a).x();
    if (std::abs(cr) < 1e-15) continue;
    const int s = cr > 0 ? 1 : -1;
    if (sign == 0) sign = s;
    if (s != sign) return false;
  }
  return sign != 0;
}

// Exact: does the triangle meet the cylinder (radius r + delta, flat caps, slab widened by delta)?
bool cylinder_hits(const SegmentVolume& s, const Vec3* tri, double delta) {
  if (!prism_hits(s, tri, delta)) return false;  // the cylinder lies inside its prism
  const auto poly = slab_polygon(s, tri, delta);
  if (poly.empty()) return false;
  const double r = s.radius_mm + delta;
  if (inside_convex(poly, Vec2::Zero())) return true;
  for (std::size_t i = 0; i < poly.size(); ++i) {
    if (point_segment_distance(Vec2::Zero(), poly[i], poly[(i + 1) % poly.size()]) <= r) return true;
  }
  return false;
}

// Is any pixel centre of the n x n grid over the prism's square inside the polygon? (What a
// plain rasterisation samples.)
bool covers_pixel_centre(const SegmentVolume& s, const Vec3* tri, int n) {
  const auto poly = slab_polygon(s, tri, 0.0);
  for (int j = 0; j < n; ++j) {
    for (int i = 0; i < n; ++i) {
      const Vec2 c(s.radius_mm * (-1.0 + (2 * i + 1.0) / n), s.radius_mm * (-1.0 + (2 * j + 1.0) / n));
      if (inside_convex(poly, c)) return true;
    }
  }
  return false;
}

struct Reference {
  const gwsim::TriangleMesh& mesh;
  std::vector<Eigen::AlignedBox3d> boxes;
  explicit Reference(const gwsim::TriangleMesh& m) : mesh(m) {
    for (const auto& f : m.faces) {
      Eigen::AlignedBox3d b;
      for (int k = 0; k < 3; ++k) b.extend(m.vertices[f[k]]);
      boxes.push_back(b);
    }
  }
  // Triangles whose box meets the segment's prism box grown by `margin`.
  std::vector<std::array<Vec3, 3>> candidates(const SegmentVolume& s, double margin) const {
    Eigen::AlignedBox3d q(s.start_mm);
    q.extend(s.end_mm);
    const double pad = s.radius_mm * std::sqrt(2.0) + margin;
    q.min().array() -= pad;
    q.max().array() += pad;
    std::vector<std::array<Vec3, 3>> out;
    for (std::size_t f = 0; f < boxes.size(); ++f) {
      if (!q.intersects(boxes[f])) continue;
      out.push_back({mesh.vertices[mesh.faces[f][0]], mesh.vertices[mesh.faces[f][1]], mesh.vertices[mesh.faces[f][2]]});
    }
    return out;
  }
  template <class Fn>
  bool any(const SegmentVolume& s, double margin, Fn fn) const {
    for (const auto& t : candidates(s, margin)) {
      if (fn(t.data())) return true;
    }
    return false;
  }
};

template <class Fn>
bool any_of(const std::vector<std::array<Vec3, 3>>& tris, Fn fn) {
  for (const auto& t : tris) {
    if (fn(t.data())) return true;
  }
  return false;
}

// Random segments around the wall of a bent tube (bend radius `bend`, lumen radius `lumen`,
// arc `arc`): starts from the axis to beyond the wall, random directions, lengths and radii.
std::vector<SegmentVolume> random_segments(int count, double bend, double lumen, double arc, double min_radius,
                                           double max_radius, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  std::normal_distribution<double> gauss;
  std::vector<SegmentVolume> out;
  for (int i = 0; i < count; ++i) {
    const double s = arc * (0.05 + 0.9 * u01(rng));
    Vec3 centre, tangent;
    if (bend > 0) {
      centre = Vec3(bend * std::cos(s), bend * std::sin(s), 0);
      tangent = Vec3(-std::sin(s), std::cos(s), 0);
    } else {
      centre = Vec3(0, 0, s);
      tangent = Vec3::UnitZ();
    }
    Vec3 off(gauss(rng), gauss(rng), gauss(rng));
    off -= off.dot(tangent) * tangent;
    off.normalize();
    const double dist = lumen * (0.5 + 0.7 * u01(rng));
    SegmentVolume seg;
    seg.start_mm = centre + dist * off;
    Vec3 dir(gauss(rng), gauss(rng), gauss(rng));
    if (i % 3 == 0) dir = tangent + 0.15 * dir;  // many nearly parallel to the wall: the hard case
    seg.end_mm = seg.start_mm + dir.normalized() * (0.3 + 2.7 * u01(rng));
    seg.radius_mm = min_radius + (max_radius - min_radius) * u01(rng);
    out.push_back(seg);
  }
  return out;
}

struct Agreement {
  int segments = 0, cylinder_hits = 0, prism_hits = 0, gl_hits = 0;
  int missed_cylinder = 0;           // exact cylinder hit, GL said no
  int gl_only_vs_prism = 0;          // GL hit, exact prism no
  int prism_only = 0;                // exact prism hit, GL no
  int unexplained = 0;               // disagreements with the prism beyond the stated slack
  int corner_hits = 0;               // GL (and prism) hit outside the cylinder: the prism's corners
};

std::ostream& operator<<(std::ostream& os, const Agreement& a) {
  return os << a.segments << " segments: exact cylinder hits " << a.cylinder_hits << ", exact prism hits "
            << a.prism_hits << ", GL hits " << a.gl_hits << "; GL missed " << a.missed_cylinder
            << " cylinder hits; vs prism: " << a.gl_only_vs_prism << " GL-only, " << a.prism_only
            << " prism-only, " << a.unexplained << " unexplained; " << a.corner_hits << " prism-corner hits";
}

// Compares GL with the references. A GL-only hit is explained when the prism grown by
// slack(segment) mm is hit; a prism-only hit when the prism shrunk by it is missed.
template <class Slack>
Agreement compare(const Reference& ref, const std::vector<SegmentVolume>& segments, const std::vector<std::uint8_t>& gl,
                  Slack slack) {
  Agreement a;
  for (std::size_t i = 0; i < segments.size(); ++i) {
    const auto& s = segments[i];
    const double slack_mm = slack(s);
    const auto tris = ref.candidates(s, slack_mm);
    const bool cyl = any_of(tris, [&](const Vec3* t) { return cylinder_hits(s, t, 0.0); });
    const bool prism = any_of(tris, [&](const Vec3* t) { return prism_hits(s, t, 0.0); });
    ++a.segments;
    a.cylinder_hits += cyl;
    a.prism_hits += prism;
    a.gl_hits += gl[i];
    if (cyl && !gl[i]) ++a.missed_cylinder;
    if (gl[i] && !cyl) ++a.corner_hits;
    if (gl[i] && !prism) {
      ++a.gl_only_vs_prism;
      if (!any_of(tris, [&](const Vec3* t) { return prism_hits(s, t, slack_mm); })) ++a.unexplained;
    }
    if (prism && !gl[i]) {
      ++a.prism_only;
      if (any_of(tris, [&](const Vec3* t) { return prism_hits(s, t, -slack_mm); })) ++a.unexplained;
    }
  }
  return a;
}

// The conservative backend's stated slack: 1e-4 mm plus 1.5% of a pixel (2r/px) beyond the
// prism, rounded up for float error.
auto conservative_slack(int px) {
  return [px](const SegmentVolume& s) { return 1e-3 + 0.02 * 2.0 * s.radius_mm / px; };
}

class GlCollision : public ::testing::Test {
 protected:
  void SetUp() override { GWSIM_REQUIRE_GL(); }
};

TEST_F(GlCollision, ConservativeModeMatchesTheExactPrismAndNeverMissesTheCylinder) {
  // ~20k triangles of about 0.4 x 0.25 mm on a bent tube of lumen radius 4 mm.
  const auto mesh = tube_mesh(20.0, 4.0, kPi / 2, 64, 160);
  const Reference ref(mesh);
  const auto segments = random_segments(3000, 20.0, 4.0, kPi / 2, 0.1, 1.0, 7);
  auto detector = gwsim::navigation::make_gl_collision_detector(mesh, {});
  EXPECT_EQ(detector->name(), "gl");
  std::vector<std::uint8_t> hits;
  const auto t0 = std::chrono::steady_clock::now();
  detector->collides(segments, hits);
  const auto t1 = std::chrono::steady_clock::now();
  ASSERT_EQ(hits.size(), segments.size());
  const Agreement a = compare(ref, segments, hits, conservative_slack(16));
  const auto t2 = std::chrono::steady_clock::now();
  std::cout << "[ info ] GL " << std::chrono::duration<double>(t1 - t0).count() << " s, exact references "
            << std::chrono::duration<double>(t2 - t1).count() << " s\n";
  std::cout << "[ info ] conservative 16 px: " << a << "\n";
  EXPECT_EQ(a.missed_cylinder, 0);
  EXPECT_EQ(a.unexplained, 0);
  EXPECT_LE(a.gl_only_vs_prism + a.prism_only, a.segments / 200);  // >= 99.5% agreement with the prism
  // The fixture must exercise both outcomes and the prism corners.
  EXPECT_GT(a.cylinder_hits, a.segments / 5);
  EXPECT_LT(a.prism_hits, a.segments * 4 / 5);
  EXPECT_GT(a.corner_hits, 0);
  const auto info = gwsim::navigation::gl_collision_info(*detector);
  ASSERT_TRUE(info.has_value());
  EXPECT_EQ(info->triangles, mesh.faces.size());
  EXPECT_EQ(info->stats.segments, segments.size());
  EXPECT_LE(info->stats.batches, (segments.size() + 255) / 256);  // one read-back per batch
}

TEST_F(GlCollision, ConservativeModeIsExactEvenAtOnePixel) {
  const auto mesh = tube_mesh(20.0, 4.0, kPi / 2, 64, 160);
  const Reference ref(mesh);
  const auto segments = random_segments(1000, 20.0, 4.0, kPi / 2, 0.1, 1.0, 11);
  gwsim::navigation::GlCollisionOptions options;
  options.framebuffer_px = 1;
  auto detector = gwsim::navigation::make_gl_collision_detector(mesh, options);
  std::vector<std::uint8_t> hits;
  detector->collides(segments, hits);
  const Agreement a = compare(ref, segments, hits, conservative_slack(1));
  std::cout << "[ info ] conservative 1 px: " << a << "\n";
  EXPECT_EQ(a.missed_cylinder, 0);
  EXPECT_EQ(a.unexplained, 0);
}

TEST_F(GlCollision, TrianglesSmallerThanAPixelAreStillFound) {
  // A finely tessellated straight tube (triangles ~0.1 x 0.05 mm) and fat segments (pixel
  // 2r/16 = 0.075..0.15 mm): many triangles fall between pixel centres.
  const auto mesh = tube_mesh(0.0, 3.0, 6.0, 192, 120);
  const Reference ref(mesh);
  const auto segments = random_segments(300, 0.0, 3.0, 6.0, 0.6, 1.2, 3);
  auto conservative = gwsim::navigation::make_gl_collision_detector(mesh, {});
  std::vector<std::uint8_t> hits;
  conservative->collides(segments, hits);
  const Agreement a = compare(ref, segments, hits, conservative_slack(16));
  std::cout << "[ info ] fine mesh, conservative 16 px: " << a << "\n";
  EXPECT_EQ(a.missed_cylinder, 0);
  EXPECT_EQ(a.unexplained, 0);
}

TEST_F(GlCollision, PlainRasterisationMissesOnlyWhatFallsBetweenPixelCentres) {
  // The paper's scheme without the conservative geometry shader: a hit needs a fragment at a
  // pixel centre. Every miss must be explained by that: no triangle slice covers a centre.
  const auto mesh = tube_mesh(20.0, 4.0, kPi / 2, 64, 160);
  const Reference ref(mesh);
  const auto segments = random_segments(2000, 20.0, 4.0, kPi / 2, 0.1, 1.0, 5);
  for (int px : {16, 1}) {
    gwsim::navigation::GlCollisionOptions options;
    options.conservative = false;
    options.framebuffer_px = px;
    auto detector = gwsim::navigation::make_gl_collision_detector(mesh, options);
    std::vector<std::uint8_t> hits;
    detector->collides(segments, hits);
    const Agreement a = compare(ref, segments, hits, [](const SegmentVolume&) { return 2e-3; });
    int missed_with_centre = 0;
    for (std::size_t i = 0; i < segments.size(); ++i) {
      const auto& s = segments[i];
      if (hits[i]) continue;
      if (ref.any(s, 0.0, [&](const Vec3* t) { return covers_pixel_centre(s, t, px); })) {
        // Float rounding can flip a centre lying on a slice's boundary; require a clear cover.
        const bool clear = ref.any(s, 0.0, [&](const Vec3* t) {
          const auto poly = slab_polygon(s, t, -2e-3);
          for (int j = 0; j < px; ++j) {
            for (int k = 0; k < px; ++k) {
              const Vec2 c(s.radius_mm * (-1.0 + (2 * k + 1.0) / px), s.radius_mm * (-1.0 + (2 * j + 1.0) / px));
              bool deep = inside_convex(poly, c);
              for (std::size_t e = 0; deep && e < poly.size(); ++e) {
                deep = point_segment_distance(c, poly[e], poly[(e + 1) % poly.size()]) > 2e-3;
              }
              if (deep) return true;
            }
          }
          return false;
        });
        missed_with_centre += clear;
      }
    }
    std::cout << "[ info ] plain " << px << " px: " << a << "; miss rate vs cylinder "
              << 100.0 * a.missed_cylinder / std::max(1, a.cylinder_hits) << "%\n";
    EXPECT_EQ(missed_with_centre, 0) << px << " px: a covered pixel centre produced no fragment";
    // No hit outside the prism: the clip volume is the prism.
    int gl_outside = 0;
    for (std::size_t i = 0; i < segments.size(); ++i) {
      const auto& s = segments[i];
      if (hits[i] && !ref.any(s, 2e-3, [&](const Vec3* t) { return prism_hits(s, t, 2e-3); })) ++gl_outside;
    }
    EXPECT_EQ(gl_outside, 0);
    if (px == 1) {
      EXPECT_GT(a.missed_cylinder, 0) << "1x1 should miss real hits on this fixture";
    }
  }
}

TEST_F(GlCollision, SingleBatchedAndUnculledQueriesAgree) {
  const auto mesh = tube_mesh(20.0, 4.0, kPi / 2, 32, 60);
  const auto segments = random_segments(300, 20.0, 4.0, kPi / 2, 0.1, 1.0, 9);
  auto batched = gwsim::navigation::make_gl_collision_detector(mesh, {});
  std::vector<std::uint8_t> reference;
  batched->collides(segments, reference);
  gwsim::navigation::GlCollisionOptions small_batches;
  small_batches.max_batch = 7;
  auto small = gwsim::navigation::make_gl_collision_detector(mesh, small_batches);
  std::vector<std::uint8_t> hits;
  small->collides(segments, hits);
  EXPECT_EQ(hits, reference);
  gwsim::navigation::GlCollisionTuning unculled;
  unculled.cpu_cluster_culling = false;
  auto whole = gwsim::navigation::make_gl_collision_detector(mesh, {}, unculled);
  whole->collides(segments, hits);
  EXPECT_EQ(hits, reference);
  for (std::size_t i = 0; i < segments.size(); i += 23) {
    EXPECT_EQ(batched->collides(segments[i]), reference[i] != 0) << i;
  }
}

TEST_F(GlCollision, KnownAnswers) {
  const auto mesh = tube_mesh(0.0, 2.0, 10.0, 32, 20);  // straight tube, lumen radius 2 mm
  auto detector = gwsim::navigation::make_gl_collision_detector(mesh, {});
  SegmentVolume s;
  s.start_mm = {0, 0, 2};
  s.end_mm = {0, 0, 8};
  s.radius_mm = 0.5;
  EXPECT_FALSE(detector->collides(s));  // on the axis
  s.start_mm = {1.0, 0, 2};
  s.end_mm = {1.0, 0, 8};
  EXPECT_FALSE(detector->collides(s));  // parallel, 0.5 mm gap to the (inscribed) polygon wall
  s.start_mm = {1.6, 0, 2};
  s.end_mm = {1.6, 0, 8};
  EXPECT_TRUE(detector->collides(s));  // parallel to the wall, overlapping it: the sliver case
  s.start_mm = {0, 0, 5};
  s.end_mm = {3, 0, 5};
  EXPECT_TRUE(detector->collides(s));  // crossing the wall
  s.start_mm = {0, 0, 20};
  s.end_mm = {0, 0, 21};
  EXPECT_FALSE(detector->collides(s));  // beyond the tube's end
}

TEST_F(GlCollision, RejectsInvalidInput) {
  const auto mesh = tube_mesh(0.0, 2.0, 10.0, 16, 4);
  EXPECT_THROW(gwsim::navigation::make_gl_collision_detector(gwsim::TriangleMesh{}, {}), gwsim::InvalidInputError);
  auto bad = mesh;
  bad.faces.push_back({0, 1, 100000});
  EXPECT_THROW(gwsim::navigation::make_gl_collision_detector(bad, {}), gwsim::InvalidInputError);
  gwsim::navigation::GlCollisionOptions options;
  options.framebuffer_px = 0;
  EXPECT_THROW(gwsim::navigation::make_gl_collision_detector(mesh, options), gwsim::InvalidInputError);
  auto detector = gwsim::navigation::make_gl_collision_detector(mesh, {});
  SegmentVolume s;
  s.start_mm = s.end_mm = {0, 0, 1};
  EXPECT_THROW(detector->collides(s), gwsim::InvalidInputError);
  s.end_mm = {0, 0, 2};
  s.radius_mm = 0.0;
  EXPECT_THROW(detector->collides(s), gwsim::InvalidInputError);
}

}  // namespace
