// Collision detector factory (CPU exact backend here; the GL backend lives in gl_collision.cpp).
#include <gwsim/core/error.h>
#include <gwsim/navigation/collision.h>

#include "cpu_collision.h"

#include "gl_collision.h"

namespace gwsim::navigation {

namespace {

class CpuCollisionDetector final : public CollisionDetector {
 public:
  explicit CpuCollisionDetector(const TriangleMesh& mesh) : bvh_(mesh) {}
  std::string name() const override { return "cpu"; }
  bool collides(const SegmentVolume& segment) override { return bvh_.collides(segment); }
  using CollisionDetector::collides;

 private:
  detail::TriangleBvh bvh_;
};

}  // namespace

std::string to_string(CollisionBackend backend) { return backend == CollisionBackend::Gl ? "gl" : "cpu"; }

CollisionBackend parse_collision_backend(const std::string& name) {
  if (name == "cpu") return CollisionBackend::Cpu;
  if (name == "gl") return CollisionBackend::Gl;
  throw InvalidInputError("backend", "must be \"cpu\" or \"gl\" (got \"" + name + "\")");
}

std::unique_ptr<CollisionDetector> make_collision_detector(CollisionBackend backend, const TriangleMesh& mesh,
                                                           const GlCollisionOptions& gl_options) {
  if (mesh.faces.empty()) throw InvalidInputError("mesh", "no triangles");
  if (backend == CollisionBackend::Cpu) return std::make_unique<CpuCollisionDetector>(mesh);
  return make_gl_collision_detector(mesh, gl_options);
}

}  // namespace gwsim::navigation
