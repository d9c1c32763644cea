// The paper's GPU collision test (section 1.3, after Lombardo, Cani, Neyret 1999): every wire
// segment is an orthographic camera looking along its axis, near plane at its start, far plane at
// its end, view volume its bounding square prism of side 2r. The vessel mesh, uploaded once, is
// rendered into a tiny framebuffer per segment; any fragment means the wall enters the prism.
//
// What this implementation adds to the paper's scheme:
//  - Batching: up to max_batch segments go in one glMultiDrawElementsIndirect (each command's
//    baseInstance selects the segment's camera), fragments set hits[segment] in a storage buffer,
//    and that buffer is read back once per batch (one GPU round trip per batch).
//  - Culling: triangles are sorted in Morton order and cut into clusters; a segment draws only
//    the clusters whose box meets its prism's box (the GPU still decides the hit).
//  - Conservative mode: a plain rasterisation samples pixel centres, so a triangle whose slice
//    through the slab falls between centres (small triangles, walls parallel to the axis, which
//    project to slivers) is missed. A geometry shader clips each triangle to the slab itself and
//    emits its projected polygon dilated by a half-pixel box (Minkowski sum), so every pixel
//    whose square the polygon touches gets a fragment. As pixel squares tile the prism's cross
//    section exactly, the test becomes the exact prism test whatever framebuffer_px is, up to a
//    slack of 1e-4 mm plus 1.5% of a pixel (2r/framebuffer_px) outside the prism.
#include "gl_collision.h"

#include <gwsim/core/error.h>
#include <gwsim/render/gl_context.h>

#include <EGL/egl.h>
#ifndef GL_GLEXT_PROTOTYPES
#define GL_GLEXT_PROTOTYPES 1
#endif
#include <GL/glcorearb.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <string>
#include <numeric>

namespace gwsim::navigation {
namespace {

const char* kVertexShader = R"(#version 450 core
layout(location = 0) in vec3 position;
layout(location = 1) in uint segment;  // per instance: the command's baseInstance = batch slot
struct Camera { vec4 origin; vec4 ax; vec4 ay; vec4 az; };
layout(std430, binding = 0) readonly buffer Cameras { Camera cameras[]; };
#ifdef CONSERVATIVE
out vec3 v_local;
flat out uint v_segment;
#else
flat out uint f_segment;
#endif
void main() {
  Camera c = cameras[segment];
  vec3 d = position - c.origin.xyz;
  // Prism coordinates: x, y in [-1, 1] across, z in [0, 1] from start to end.
  vec3 l = vec3(dot(d, c.ax.xyz), dot(d, c.ay.xyz), dot(d, c.az.xyz));
#ifdef CONSERVATIVE
  v_local = l;
  v_segment = segment;
  gl_Position = vec4(l.xy, 0.0, 1.0);
#else
  f_segment = segment;
  gl_Position = vec4(l.xy, 2.0 * l.z - 1.0, 1.0);  // near plane z = 0, far plane z = 1
#endif
}
)";

const char* kGeometryShader = R"(#version 450 core
layout(triangles) in;
layout(triangle_strip, max_vertices = 45) out;
in vec3 v_local[];
flat in uint v_segment[];
flat out uint f_segment;
uniform float dilation;  // NDC: half a pixel plus slack for the rasteriser's snapping
uint seg;
void emit(vec2 p) { gl_Position = vec4(p, 0.0, 1.0); f_segment = seg; EmitVertex(); }
void main() {
  seg = v_segment[0];
  // Trivial reject: all three corners beyond one face of the (dilated) prism.
  vec3 l0 = v_local[0], l1 = v_local[1], l2 = v_local[2];
  vec3 lo3 = min(l0, min(l1, l2)), hi3 = max(l0, max(l1, l2));
  float reach = 1.0 + dilation;
  if (lo3.x > reach || lo3.y > reach || hi3.x < -reach || hi3.y < -reach || lo3.z > 1.0 || hi3.z < 0.0) return;
  vec3 a[4];
  int na = 0;
  for (int i = 0; i < 3; ++i) {  // clip to z >= 0 (near plane)
    vec3 p = v_local[i], q = v_local[(i + 1) % 3];
    if (p.z >= 0.0) a[na++] = p;
    if ((p.z >= 0.0) != (q.z >= 0.0)) a[na++] = mix(p, q, p.z / (p.z - q.z));
  }
  vec2 b[5];
  int nb = 0;
  for (int i = 0; i < na; ++i) {  // clip to z <= 1 (far plane)
    vec3 p = a[i], q = a[(i + 1) % na];
    float dp = 1.0 - p.z, dq = 1.0 - q.z;
    if (dp >= 0.0) b[nb++] = p.xy;
    if ((dp >= 0.0) != (dq >= 0.0)) b[nb++] = mix(p, q, dp / (dp - dq)).xy;
  }
  if (nb == 0) return;
  vec2 lo = b[0], hi = b[0];
  for (int i = 1; i < nb; ++i) { lo = min(lo, b[i]); hi = max(hi, b[i]); }
  if (any(greaterThan(lo, vec2(1.0 + dilation))) || any(lessThan(hi, vec2(-1.0 - dilation)))) return;
  if (nb >= 3) {  // the polygon itself, as a zigzag strip (it is convex)
    emit(b[0]);
    emit(b[1]);
    int l = 2, r = nb - 1;
    bool right = true;
    while (l <= r) {
      if (right) emit(b[r--]); else emit(b[l++]);
      right = !right;
    }
    EndPrimitive();
  }
  // Plus the polygon swept by a box of half-side `dilation`: a box at every vertex and, along
  // every edge, the parallelogram between the box corners farthest from the edge. Together they
  // are the Minkowski sum of the polygon and the box, degenerate slivers and points included,
  // so a pixel centre is covered exactly when the pixel's square (slightly enlarged) touches it.
  int edges = nb <= 2 ? nb - 1 : nb;
  for (int i = 0; i < nb; ++i) {
    vec2 p = b[i];
    emit(p + vec2(-dilation, -dilation));
    emit(p + vec2(dilation, -dilation));
    emit(p + vec2(-dilation, dilation));
    emit(p + vec2(dilation, dilation));
    EndPrimitive();
  }
  for (int i = 0; i < edges; ++i) {
    vec2 p = b[i], q = b[(i + 1) % nb];
    vec2 d = q - p;
    vec2 c = vec2(d.y >= 0.0 ? -dilation : dilation, d.x >= 0.0 ? dilation : -dilation);  // corner along the edge normal
    emit(p + c);
    emit(p - c);
    emit(q + c);
    emit(q - c);
    EndPrimitive();
  }
}
)";

const char* kFragmentShader = R"(#version 450 core
flat in uint f_segment;
layout(std430, binding = 1) buffer Hits { uint hits[]; };
void main() { hits[f_segment] = 1u; }
)";

struct GpuCamera {
  float origin[4];
  float ax[4];
  float ay[4];
  float az[4];
};
static_assert(sizeof(GpuCamera) == 64);

struct DrawCommand {
  GLuint count;
  GLuint instance_count;
  GLuint first_index;
  GLint base_vertex;
  GLuint base_instance;
};

struct Box3f {
  Eigen::Vector3f lo = Eigen::Vector3f::Constant(std::numeric_limits<float>::max());
  Eigen::Vector3f hi = Eigen::Vector3f::Constant(-std::numeric_limits<float>::max());
  void add(const Eigen::Vector3f& p) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  void add(const Box3f& b) {
    lo = lo.cwiseMin(b.lo);
    hi = hi.cwiseMax(b.hi);
  }
  bool overlaps(const Box3f& b) const { return (lo.array() <= b.hi.array()).all() && (b.lo.array() <= hi.array()).all(); }
};

struct Cluster {
  Box3f box;
  GLuint first_index = 0;  // into the index buffer
  GLuint index_count = 0;
};

constexpr std::size_t kFanOut = 16;

std::uint32_t spread_bits(std::uint32_t v) {  // 10 bits -> every third bit
  v &= 0x3ff;
  v = (v | (v << 16)) & 0x030000ff;
  v = (v | (v << 8)) & 0x0300f00f;
  v = (v | (v << 4)) & 0x030c30c3;
  v = (v | (v << 2)) & 0x09249249;
  return v;
}

Eigen::Vector3d any_perpendicular(const Eigen::Vector3d& d) {
  const Eigen::Vector3d a = std::abs(d.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  return d.cross(a).normalized();
}

class GlCollisionDetector final : public CollisionDetector {
 public:
  GlCollisionDetector(const TriangleMesh& mesh, const GlCollisionOptions& options, const GlCollisionTuning& tuning)
      : options_(options), tuning_(tuning) {
    validate(mesh);
    try {
      context_ = std::make_unique<render::GlContext>();
      build(mesh);
    } catch (const render::GlUnavailableError& e) {
      release();
      throw GlUnavailableError(std::string("GL collision backend: ") + e.what());
    }
  }
  ~GlCollisionDetector() override { release(); }

  std::string name() const override { return "gl"; }

  bool collides(const SegmentVolume& segment) override {
    collides(std::span<const SegmentVolume>(&segment, 1), single_);
    return single_[0] != 0;
  }

  void collides(std::span<const SegmentVolume> segments, std::vector<std::uint8_t>& hits) override {
    hits.assign(segments.size(), 0);
    if (segments.empty()) return;
    try {
      context_->make_current();
    } catch (const render::GlUnavailableError& e) {
      throw GlUnavailableError(std::string("GL collision backend: ") + e.what());
    }
    bind_state();
    const std::size_t batch_size = static_cast<std::size_t>(options_.max_batch);
    for (std::size_t begin = 0; begin < segments.size(); begin += batch_size) {
      const std::size_t n = std::min(batch_size, segments.size() - begin);
      run_batch(segments.subspan(begin, n), hits.data() + begin);
    }
  }

  GlCollisionInfo info() const {
    GlCollisionInfo i;
    i.renderer = context_->renderer();
    i.version = context_->version();
    i.platform = context_->platform();
    i.triangles = triangle_count_;
    i.clusters = clusters_.size();
    i.stats = stats_;
    return i;
  }

 private:
  void validate(const TriangleMesh& mesh) const {
    if (mesh.faces.empty()) throw InvalidInputError("mesh", "no triangles");
    if (mesh.faces.size() > (std::size_t{1} << 28)) throw InvalidInputError("mesh", "more than 2^28 triangles");
    const auto nv = static_cast<std::int64_t>(mesh.vertices.size());
    for (const auto& f : mesh.faces) {
      for (int k = 0; k < 3; ++k) {
        if (f[k] < 0 || f[k] >= nv) throw InvalidInputError("mesh", "face index out of range");
      }
    }
    for (const auto& v : mesh.vertices) {
      if (!v.allFinite()) throw InvalidInputError("mesh", "vertex coordinates are not finite");
    }
    if (options_.framebuffer_px < 1 || options_.framebuffer_px > 4096) {
      throw InvalidInputError("GlCollisionOptions.framebuffer_px", "must be 1..4096");
    }
    if (options_.max_batch < 1 || options_.max_batch > 65536) {
      throw InvalidInputError("GlCollisionOptions.max_batch", "must be 1..65536");
    }
    if (tuning_.cluster_triangles < 1 || tuning_.cluster_triangles > (1 << 20)) {
      throw InvalidInputError("GlCollisionTuning.cluster_triangles", "must be 1..2^20");
    }
  }

  void build(const TriangleMesh& mesh) {
    // Mesh coordinates relative to the box centre keep float precision near 1e-5 mm.
    const Box3 box = bounding_box(mesh);
    centre_ = 0.5 * (box.min + box.max);
    std::vector<float> positions(mesh.vertices.size() * 3);
    for (std::size_t i = 0; i < mesh.vertices.size(); ++i) {
      for (int k = 0; k < 3; ++k) positions[3 * i + k] = static_cast<float>(mesh.vertices[i][k] - centre_[k]);
    }
    // Morton order of centroids, then fixed-size clusters: spatially compact index ranges.
    const std::size_t nf = mesh.faces.size();
    triangle_count_ = nf;
    std::vector<std::uint32_t> codes(nf);
    const Eigen::Vector3d extent = (box.max - box.min).cwiseMax(Eigen::Vector3d::Constant(1e-9));
    for (std::size_t f = 0; f < nf; ++f) {
      const auto& t = mesh.faces[f];
      const Eigen::Vector3d c = (mesh.vertices[t[0]] + mesh.vertices[t[1]] + mesh.vertices[t[2]]) / 3.0;
      const Eigen::Vector3d q = ((c - box.min).cwiseQuotient(extent) * 1023.0).cwiseMax(0.0).cwiseMin(1023.0);
      codes[f] = spread_bits(static_cast<std::uint32_t>(q.x())) | (spread_bits(static_cast<std::uint32_t>(q.y())) << 1) |
                 (spread_bits(static_cast<std::uint32_t>(q.z())) << 2);
    }
    std::vector<std::uint32_t> order(nf);
    std::iota(order.begin(), order.end(), 0u);
    std::stable_sort(order.begin(), order.end(), [&](std::uint32_t a, std::uint32_t b) { return codes[a] < codes[b]; });
    std::vector<std::uint32_t> indices;
    indices.reserve(3 * nf);
    const std::size_t per_cluster = tuning_.cpu_cluster_culling ? static_cast<std::size_t>(tuning_.cluster_triangles) : nf;
    for (std::size_t begin = 0; begin < nf; begin += per_cluster) {
      Cluster c;
      c.first_index = static_cast<GLuint>(indices.size());
      for (std::size_t i = begin; i < std::min(nf, begin + per_cluster); ++i) {
        for (int k = 0; k < 3; ++k) {
          const auto v = static_cast<std::uint32_t>(mesh.faces[order[i]][k]);
          indices.push_back(v);
          c.box.add(Eigen::Vector3f(positions[3 * v], positions[3 * v + 1], positions[3 * v + 2]));
        }
      }
      c.index_count = static_cast<GLuint>(indices.size()) - c.first_index;
      clusters_.push_back(c);
    }
    // A box hierarchy over consecutive clusters (fan-out kFanOut): culling stays logarithmic.
    std::vector<Box3f> level;
    for (const auto& c : clusters_) level.push_back(c.box);
    while (level.size() > static_cast<std::size_t>(kFanOut)) {
      std::vector<Box3f> up;
      for (std::size_t g = 0; g < level.size(); g += kFanOut) {
        Box3f b;
        for (std::size_t c = g; c < std::min(level.size(), g + kFanOut); ++c) b.add(level[c]);
        up.push_back(b);
      }
      levels_.push_back(std::move(up));
      level = levels_.back();
    }
    std::reverse(levels_.begin(), levels_.end());  // levels_[0]: the coarsest

    const std::string conservative_define = "#define CONSERVATIVE 1\n";
    std::string vs = kVertexShader;
    if (options_.conservative) vs.insert(vs.find('\n') + 1, conservative_define);
    if (options_.conservative) {
      program_ = render::link_program({{render::ShaderStage::Vertex, vs},
                                       {render::ShaderStage::Geometry, kGeometryShader},
                                       {render::ShaderStage::Fragment, kFragmentShader}},
                                      "GL collision (conservative)");
      // Half a pixel (a pixel centre is covered iff the polygon touches that pixel's square),
      // plus 1.5% of it, several times llvmpipe's 1/256 px sub-pixel snapping.
      const float half_pixel = 1.0f / static_cast<float>(options_.framebuffer_px);
      dilation_ = half_pixel * 1.03f;
      glProgramUniform1f(program_, glGetUniformLocation(program_, "dilation"), dilation_);
    } else {
      program_ = render::link_program({{render::ShaderStage::Vertex, vs}, {render::ShaderStage::Fragment, kFragmentShader}},
                                      "GL collision (plain)");
      dilation_ = 0.0f;
    }

    glCreateVertexArrays(1, &vao_);
    glCreateBuffers(1, &vbo_);
    glCreateBuffers(1, &ebo_);
    glCreateBuffers(1, &slot_buffer_);
    glCreateBuffers(1, &camera_buffer_);
    glCreateBuffers(1, &hit_buffer_);
    glCreateBuffers(1, &indirect_buffer_);
    glNamedBufferStorage(vbo_, static_cast<GLsizeiptr>(positions.size() * sizeof(float)), positions.data(), 0);
    glNamedBufferStorage(ebo_, static_cast<GLsizeiptr>(indices.size() * sizeof(std::uint32_t)), indices.data(), 0);
    std::vector<std::uint32_t> slots(static_cast<std::size_t>(options_.max_batch));
    std::iota(slots.begin(), slots.end(), 0u);
    glNamedBufferStorage(slot_buffer_, static_cast<GLsizeiptr>(slots.size() * sizeof(std::uint32_t)), slots.data(), 0);
    glNamedBufferStorage(camera_buffer_, static_cast<GLsizeiptr>(slots.size() * sizeof(GpuCamera)), nullptr,
                         GL_DYNAMIC_STORAGE_BIT);
    glNamedBufferStorage(hit_buffer_, static_cast<GLsizeiptr>(slots.size() * sizeof(std::uint32_t)), nullptr,
                         GL_DYNAMIC_STORAGE_BIT | GL_MAP_READ_BIT);
    reserve_commands(static_cast<std::size_t>(options_.max_batch) * 4);

    glVertexArrayVertexBuffer(vao_, 0, vbo_, 0, 3 * sizeof(float));
    glEnableVertexArrayAttrib(vao_, 0);
    glVertexArrayAttribFormat(vao_, 0, 3, GL_FLOAT, GL_FALSE, 0);
    glVertexArrayAttribBinding(vao_, 0, 0);
    glVertexArrayVertexBuffer(vao_, 1, slot_buffer_, 0, sizeof(std::uint32_t));
    glEnableVertexArrayAttrib(vao_, 1);
    glVertexArrayAttribIFormat(vao_, 1, 1, GL_UNSIGNED_INT, 0);
    glVertexArrayAttribBinding(vao_, 1, 1);
    glVertexArrayBindingDivisor(vao_, 1, 1);
    glVertexArrayElementBuffer(vao_, ebo_);

    // No attachments: fragments only run the shader that marks the hit.
    glCreateFramebuffers(1, &fbo_);
    glNamedFramebufferParameteri(fbo_, GL_FRAMEBUFFER_DEFAULT_WIDTH, options_.framebuffer_px);
    glNamedFramebufferParameteri(fbo_, GL_FRAMEBUFFER_DEFAULT_HEIGHT, options_.framebuffer_px);
    if (glCheckNamedFramebufferStatus(fbo_, GL_DRAW_FRAMEBUFFER) != GL_FRAMEBUFFER_COMPLETE) {
      throw render::GlUnavailableError("the attachment-less framebuffer is incomplete");
    }
    if (const GLenum err = glGetError(); err != GL_NO_ERROR) {
      throw render::GlUnavailableError("OpenGL error " + std::to_string(err) + " while uploading the mesh");
    }
  }

  void reserve_commands(std::size_t n) {
    if (n <= command_capacity_) return;
    command_capacity_ = std::max(n, command_capacity_ * 2);
    glNamedBufferData(indirect_buffer_, static_cast<GLsizeiptr>(command_capacity_ * sizeof(DrawCommand)), nullptr,
                      GL_STREAM_DRAW);
  }

  void bind_state() {
    glBindFramebuffer(GL_DRAW_FRAMEBUFFER, fbo_);
    glViewport(0, 0, options_.framebuffer_px, options_.framebuffer_px);
    glDisable(GL_DEPTH_TEST);
    glDisable(GL_CULL_FACE);
    glDisable(GL_SCISSOR_TEST);
    glDisable(GL_RASTERIZER_DISCARD);
    glUseProgram(program_);
    glBindVertexArray(vao_);
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 0, camera_buffer_);
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 1, hit_buffer_);
    glBindBuffer(GL_DRAW_INDIRECT_BUFFER, indirect_buffer_);
  }

  // The camera of one segment and the box of its (enlarged) prism, relative to centre_.
  void prepare(const SegmentVolume& s, GpuCamera& cam, Box3f& box) const {
    const Eigen::Vector3d d = s.end_mm - s.start_mm;
    const double length = d.norm();
    if (!s.start_mm.allFinite() || !s.end_mm.allFinite() || !std::isfinite(s.radius_mm)) {
      throw InvalidInputError("segment", "coordinates or radius not finite");
    }
    if (!(length > 0.0)) throw InvalidInputError("segment", "zero length");
    if (!(s.radius_mm > 0.0)) throw InvalidInputError("segment", "radius_mm must be positive");
    const Eigen::Vector3d axis = d / length;
    const Eigen::Vector3d e1 = any_perpendicular(axis), e2 = axis.cross(e1);
    // A rounded end's ball lies within the prism prolonged by r.
    const double reach = length + (s.rounded_end ? s.radius_mm : 0.0);
    // Conservative slack for float rounding (1e-5 mm at these magnitudes, taken 10x).
    const double slack = options_.conservative ? 1e-4 + 1e-6 * (s.start_mm - centre_).norm() : 0.0;
    const Eigen::Vector3d origin = s.start_mm - axis * slack - centre_;
    const double half_side = s.radius_mm + slack;
    const Eigen::Vector3d ax = e1 / half_side, ay = e2 / half_side, az = axis / (reach + 2 * slack);
    for (int k = 0; k < 3; ++k) {
      cam.origin[k] = static_cast<float>(origin[k]);
      cam.ax[k] = static_cast<float>(ax[k]);
      cam.ay[k] = static_cast<float>(ay[k]);
      cam.az[k] = static_cast<float>(az[k]);
    }
    cam.origin[3] = cam.ax[3] = cam.ay[3] = cam.az[3] = 0.0f;
    // The dilated polygon reaches `dilation` (NDC) beyond the prism side: cull with that too.
    const double lateral = half_side * (1.0 + dilation_) * 1.001;
    const Eigen::Vector3d spread = lateral * (e1.cwiseAbs() + e2.cwiseAbs());
    const Eigen::Vector3d a = origin, b = origin + axis * (reach + 2 * slack);
    box = Box3f{};
    box.add((a.cwiseMin(b) - spread).cast<float>());
    box.add((a.cwiseMax(b) + spread).cast<float>());
    // float rounding of the box corners must not cull a touching cluster
    box.lo.array() -= 1e-4f * (1.0f + box.lo.cwiseAbs().array());
    box.hi.array() += 1e-4f * (1.0f + box.hi.cwiseAbs().array());
  }

  void run_batch(std::span<const SegmentVolume> segments, std::uint8_t* hits) {
    const std::size_t n = segments.size();
    cameras_.resize(n);
    commands_.clear();
    bool any = false;
    for (std::size_t i = 0; i < n; ++i) {
      Box3f box;
      prepare(segments[i], cameras_[i], box);
      const auto slot = static_cast<GLuint>(i);
      // Consecutive clusters merge into one command (one contiguous index range).
      auto add_range = [&](const Cluster& c) {
        if (!commands_.empty() && commands_.back().base_instance == slot &&
            commands_.back().first_index + commands_.back().count == c.first_index) {
          commands_.back().count += c.index_count;
        } else {
          commands_.push_back({c.index_count, 1, c.first_index, 0, slot});
        }
        any = true;
      };
      cull(0, 0, levels_.empty() ? clusters_.size() : levels_[0].size(), box, add_range);
    }
    stats_.segments += n;
    if (!any) return;  // no cluster near any segment: no wall can enter any prism
    ++stats_.batches;
    stats_.draws += commands_.size();
    for (const auto& c : commands_) stats_.triangles_drawn += c.count / 3;
    glNamedBufferSubData(camera_buffer_, 0, static_cast<GLsizeiptr>(n * sizeof(GpuCamera)), cameras_.data());
    const GLuint zero = 0;
    glClearNamedBufferSubData(hit_buffer_, GL_R32UI, 0, static_cast<GLsizeiptr>(n * sizeof(GLuint)), GL_RED_INTEGER,
                              GL_UNSIGNED_INT, &zero);
    reserve_commands(commands_.size());
    glNamedBufferSubData(indirect_buffer_, 0, static_cast<GLsizeiptr>(commands_.size() * sizeof(DrawCommand)),
                         commands_.data());
    glMultiDrawElementsIndirect(GL_TRIANGLES, GL_UNSIGNED_INT, nullptr, static_cast<GLsizei>(commands_.size()), 0);
    glMemoryBarrier(GL_BUFFER_UPDATE_BARRIER_BIT);
    readback_.resize(n);
    glGetNamedBufferSubData(hit_buffer_, 0, static_cast<GLsizeiptr>(n * sizeof(GLuint)), readback_.data());
    if (const GLenum err = glGetError(); err != GL_NO_ERROR) {
      throw GlUnavailableError("GL collision backend: OpenGL error " + std::to_string(err) + " in a batch draw");
    }
    for (std::size_t i = 0; i < n; ++i) hits[i] = readback_[i] != 0 ? 1 : 0;
  }

  // Visits the clusters under nodes [first, last) of hierarchy level `depth` that meet `box`.
  template <class Visit>
  void cull(std::size_t depth, std::size_t first, std::size_t last, const Box3f& box, Visit& visit) const {
    if (depth == levels_.size()) {
      for (std::size_t c = first; c < last; ++c) {
        if (clusters_[c].box.overlaps(box)) visit(clusters_[c]);
      }
      return;
    }
    const auto& level = levels_[depth];
    const std::size_t below = depth + 1 == levels_.size() ? clusters_.size() : levels_[depth + 1].size();
    for (std::size_t g = first; g < last; ++g) {
      if (level[g].overlaps(box)) cull(depth + 1, g * kFanOut, std::min(below, (g + 1) * kFanOut), box, visit);
    }
  }

  void release() {
    if (!context_) return;
    try {
      context_->make_current();
    } catch (...) {
      return;  // the context dies with its objects
    }
    const GLuint buffers[] = {vbo_, ebo_, slot_buffer_, camera_buffer_, hit_buffer_, indirect_buffer_};
    for (GLuint b : buffers) {
      if (b) glDeleteBuffers(1, &b);
    }
    if (vao_) glDeleteVertexArrays(1, &vao_);
    if (fbo_) glDeleteFramebuffers(1, &fbo_);
    render::delete_program(program_);
    vbo_ = ebo_ = slot_buffer_ = camera_buffer_ = hit_buffer_ = indirect_buffer_ = vao_ = fbo_ = program_ = 0;
  }

  GlCollisionOptions options_;
  GlCollisionTuning tuning_;
  std::unique_ptr<render::GlContext> context_;
  Eigen::Vector3d centre_ = Eigen::Vector3d::Zero();
  std::size_t triangle_count_ = 0;
  std::vector<Cluster> clusters_;
  std::vector<std::vector<Box3f>> levels_;  // coarse to fine, above the clusters
  float dilation_ = 0.0f;
  GLuint program_ = 0, vao_ = 0, vbo_ = 0, ebo_ = 0, slot_buffer_ = 0, camera_buffer_ = 0, hit_buffer_ = 0,
         indirect_buffer_ = 0, fbo_ = 0;
  std::size_t command_capacity_ = 0;
  std::vector<GpuCamera> cameras_;
  std::vector<DrawCommand> commands_;
  std::vector<GLuint> readback_;
  std::vector<std::uint8_t> single_;
  GlCollisionStats stats_;
};

}  // namespace

std::unique_ptr<CollisionDetector> make_gl_collision_detector(const TriangleMesh& mesh, const GlCollisionOptions& options,
                                                              const GlCollisionTuning& tuning) {
  return std::make_unique<GlCollisionDetector>(mesh, options, tuning);
}

std::unique_ptr<CollisionDetector> make_gl_collision_detector(const TriangleMesh& mesh, const GlCollisionOptions& options) {
  return make_gl_collision_detector(mesh, options, GlCollisionTuning{});
}

std::optional<GlCollisionInfo> gl_collision_info(const CollisionDetector& detector) {
  if (const auto* gl = dynamic_cast<const GlCollisionDetector*>(&detector)) return gl->info();
  return std::nullopt;
}

}  // namespace gwsim::navigation
