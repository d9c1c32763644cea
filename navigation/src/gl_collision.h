#pragma once
// Internal: the GL collision backend (paper section 1.3, Lombardo et al. 1999), built by
// make_collision_detector(CollisionBackend::Gl, ...) in collision.cpp. See gl_collision.cpp.

#include <gwsim/core/mesh.h>
#include <gwsim/navigation/collision.h>

#include <cstdint>
#include <memory>
#include <optional>
#include <string>

namespace gwsim::navigation {

/// Implementation knobs of the GL backend (benchmarks and tests; the defaults are the tuned ones).
struct GlCollisionTuning {
  int cluster_triangles = 8;       ///< triangles per culling cluster (Morton-ordered), 1..2^20
  bool cpu_cluster_culling = true;  ///< false: every segment draws the whole mesh (the paper's scheme)
};

/// Work done so far by a GL detector.
struct GlCollisionStats {
  std::uint64_t segments = 0;         ///< segments queried
  std::uint64_t batches = 0;          ///< GPU submissions (one read-back each)
  std::uint64_t draws = 0;            ///< indirect draw commands (index ranges) submitted
  std::uint64_t triangles_drawn = 0;  ///< triangles sent to the GPU, summed over segments
};

struct GlCollisionInfo {
  std::string renderer, version, platform;  ///< GL_RENDERER, GL_VERSION, EGL platform
  std::size_t triangles = 0;
  std::size_t clusters = 0;
  GlCollisionStats stats;
};

/// The GL detector for `mesh` (uploaded once). A segment's view volume is the square prism
/// |x|, |y| <= r, 0 <= z <= L in the frame z = axis, x = normalize(axis x (|axis.x| < 0.9 ? X : Y)),
/// y = z x x. options.conservative (default): exact for that prism up to 1e-4 mm + 1.5% of a pixel
/// (2r / framebuffer_px) outside it; never misses a triangle entering the cylinder. Not
/// conservative: the paper's plain rasterisation, which misses slices between pixel centres. The detector owns its own headless GL context
/// and makes it current at every query, so it can share a thread with other contexts.
/// collides() throws InvalidInputError for a zero-length or non-finite segment or radius <= 0.
/// Throws GlUnavailableError when no GL 4.5 context can be opened or the driver refuses the
/// shaders; InvalidInputError for an empty mesh, bad face indices, non-finite vertices or
/// options out of range (framebuffer_px 1..4096, max_batch 1..65536).
std::unique_ptr<CollisionDetector> make_gl_collision_detector(const TriangleMesh& mesh, const GlCollisionOptions& options);
std::unique_ptr<CollisionDetector> make_gl_collision_detector(const TriangleMesh& mesh, const GlCollisionOptions& options,
                                                              const GlCollisionTuning& tuning);

/// Context strings and counters of a detector made by make_gl_collision_detector; nullopt for
/// another backend.
std::optional<GlCollisionInfo> gl_collision_info(const CollisionDetector& detector);

}  // namespace gwsim::navigation
