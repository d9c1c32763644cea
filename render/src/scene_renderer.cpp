// SceneRenderer: the GL drawing of render_scene in whatever OpenGL 4.5 core context is current.
// No EGL here: the window front end (gwsim view) uses it in a GLFW window's context.
#include "gl_core.h"

#include <gwsim/core/error.h>
#include <gwsim/render/gl_context.h>
#include <gwsim/render/scene_renderer.h>

#include <Eigen/Geometry>
#include <Eigen/LU>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstddef>
#include <cstdio>
#include <limits>
#include <memory>
#include <numeric>
#include <string>
#include <vector>

namespace gwsim::render {
namespace {

constexpr double kPi = 3.14159265358979323846;

struct Vertex {
  float position[3];
  float normal[3];
  float colour[4];
};

void set_vertex(Vertex& v, const Eigen::Vector3d& p, const Eigen::Vector3d& n, const Colour& c, double alpha) {
  for (int i = 0; i < 3; ++i) {
    v.position[i] = static_cast<float>(p[i]);
    v.normal[i] = static_cast<float>(n[i]);
  }
  v.colour[0] = static_cast<float>(c.r);
  v.colour[1] = static_cast<float>(c.g);
  v.colour[2] = static_cast<float>(c.b);
  v.colour[3] = static_cast<float>(alpha);
}

bool finite(const Eigen::Vector3d& p) { return p.allFinite(); }

void check_colour(const Colour& c, const std::string& field) {
  if (!std::isfinite(c.r) || !std::isfinite(c.g) || !std::isfinite(c.b)) {
    throw InvalidInputError(field, "colour is not finite");
  }
}

// ---------------------------------------------------------------------------------------------
// Validation and bounds

struct Bounds {
  Eigen::Vector3d min = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector3d max = Eigen::Vector3d::Constant(-std::numeric_limits<double>::infinity());
  void add(const Eigen::Vector3d& p, double pad = 0.0) {
    min = min.cwiseMin(p - Eigen::Vector3d::Constant(pad));
    max = max.cwiseMax(p + Eigen::Vector3d::Constant(pad));
  }
  bool empty() const { return !(min.x() <= max.x()); }
};

Bounds validate_and_bound(const Scene& scene) {
  Bounds b;
  for (std::size_t i = 0; i < scene.meshes.size(); ++i) {
    const auto& m = scene.meshes[i];
    const std::string field = "scene.meshes[" + std::to_string(i) + "]";
    check_colour(m.colour, field);
    if (!std::isfinite(m.opacity)) throw InvalidInputError(field, "opacity is not finite");
    for (const auto& v : m.mesh.vertices) {
      if (!finite(v)) throw InvalidInputError(field, "vertex coordinates are not finite");
    }
    const auto n = static_cast<std::int64_t>(m.mesh.vertices.size());
    for (const auto& f : m.mesh.faces) {
      for (int k = 0; k < 3; ++k) {
        if (f[k] < 0 || f[k] >= n) throw InvalidInputError(field, "face index out of range");
      }
    }
    if (m.opacity <= 0.0) continue;
    for (const auto& f : m.mesh.faces) {
      for (int k = 0; k < 3; ++k) b.add(m.mesh.vertices[f[k]]);
    }
  }
  for (std::size_t i = 0; i < scene.centerlines.size(); ++i) {
    const auto& c = scene.centerlines[i];
    const std::string field = "scene.centerlines[" + std::to_string(i) + "]";
    check_colour(c.colour, field);
    if (!(c.line_width_px > 0.0) || !std::isfinite(c.line_width_px)) {
      throw InvalidInputError(field, "line_width_px must be positive");
    }
    const auto n = static_cast<int>(c.centerline.nodes.size());
    for (const auto& node : c.centerline.nodes) {
      if (!finite(node.position_mm)) throw InvalidInputError(field, "node position is not finite");
    }
    for (const auto& br : c.centerline.branches) {
      for (int idx : br.nodes) {
        if (idx < 0 || idx >= n) throw InvalidInputError(field, "branch node index out of range");
        b.add(c.centerline.nodes[idx].position_mm);
      }
    }
  }
  for (std::size_t i = 0; i < scene.wires.size(); ++i) {
    const auto& w = scene.wires[i];
    const std::string field = "scene.wires[" + std::to_string(i) + "]";
    check_colour(w.colour, field);
    if (!(w.radius_mm > 0.0) || !std::isfinite(w.radius_mm)) throw InvalidInputError(field, "radius_mm must be positive");
    if (!w.segment_colours.empty() && w.segment_colours.size() + 1 != w.joints_mm.size()) {
      throw InvalidInputError(field, "segment_colours must have joints_mm.size() - 1 entries (got " +
                                         std::to_string(w.segment_colours.size()) + " for " +
                                         std::to_string(w.joints_mm.size()) + " joints)");
    }
    for (const auto& c : w.segment_colours) check_colour(c, field + ".segment_colours");
    for (const auto& p : w.joints_mm) {
      if (!finite(p)) throw InvalidInputError(field, "joint position is not finite");
      b.add(p, w.radius_mm);
    }
  }
  return b;
}

// ---------------------------------------------------------------------------------------------
// Geometry built on the CPU (positions relative to the scene centre, which keeps floats precise)

struct Camera {
  Eigen::Matrix4f view = Eigen::Matrix4f::Identity();
  Eigen::Matrix4f projection = Eigen::Matrix4f::Identity();
  Eigen::Matrix4d view_d = Eigen::Matrix4d::Identity();
  Eigen::Matrix4d projection_d = Eigen::Matrix4d::Identity();
  Eigen::Vector3d forward{0, 0, -1};
  Eigen::Vector3d eye{0, 0, 0};  // perspective only (relative to the centre)
  bool perspective = false;
};

Camera make_camera(const View& v, const Bounds& bounds, const Eigen::Vector3d& centre, double aspect, double margin,
                   double zoom = 1.0) {
  Camera cam;
  const Eigen::Vector3d f = v.direction.normalized();
  const Eigen::Vector3d right = f.cross(v.up).normalized();
  const Eigen::Vector3d up = right.cross(f);
  cam.forward = f;
  cam.perspective = v.perspective;
  Eigen::Vector3d lo = bounds.empty() ? Eigen::Vector3d::Constant(-1) : Eigen::Vector3d(bounds.min - centre);
  Eigen::Vector3d hi = bounds.empty() ? Eigen::Vector3d::Constant(1) : Eigen::Vector3d(bounds.max - centre);
  // Degenerate boxes (a single point, a flat wire) still need a visible extent.
  const double diag = std::max((hi - lo).norm(), 1e-3);
  lo -= Eigen::Vector3d::Constant(diag * 1e-3);
  hi += Eigen::Vector3d::Constant(diag * 1e-3);
  double ext_r = 0, ext_u = 0, ext_f = 0;
  for (int c = 0; c < 8; ++c) {
    const Eigen::Vector3d p((c & 1) ? hi.x() : lo.x(), (c & 2) ? hi.y() : lo.y(), (c & 4) ? hi.z() : lo.z());
    ext_r = std::max(ext_r, std::abs(p.dot(right)));
    ext_u = std::max(ext_u, std::abs(p.dot(up)));
    ext_f = std::max(ext_f, std::abs(p.dot(f)));
  }
  const double scale = 1.0 / (1.0 - 2.0 * margin);
  Eigen::Matrix4d view = Eigen::Matrix4d::Identity();
  Eigen::Matrix4d proj = Eigen::Matrix4d::Zero();
  if (!v.perspective) {
    const double half_h = std::max(ext_u, ext_r / aspect) * scale;
    const double half_w = half_h * aspect;
    const double depth = ext_f * 1.05 + diag * 1e-3;
    // Eye at the centre looking along f; the ortho volume spans [-depth, depth] around it.
    view.block<1, 3>(0, 0) = right.transpose();
    view.block<1, 3>(1, 0) = up.transpose();
    view.block<1, 3>(2, 0) = -f.transpose();
    proj(0, 0) = 1.0 / half_w;
    proj(1, 1) = 1.0 / half_h;
    proj(2, 2) = -1.0 / depth;
    proj(3, 3) = 1.0;
  } else {
    const double radius = 0.5 * (hi - lo).norm();
    const double fov_v = v.field_of_view_rad;
    const double fov_h = 2.0 * std::atan(std::tan(fov_v / 2) * aspect);
    const double distance = radius * scale / std::sin(std::min(fov_v, fov_h) / 2);
    cam.eye = -f * distance;
    const double near_plane = std::max(distance - radius * 1.1, distance * 1e-3);
    const double far_plane = distance + radius * 1.1;
    view.block<1, 3>(0, 0) = right.transpose();
    view.block<1, 3>(1, 0) = up.transpose();
    view.block<1, 3>(2, 0) = -f.transpose();
    view.block<3, 1>(0, 3) = -view.block<3, 3>(0, 0) * cam.eye;
    const double t = 1.0 / std::tan(fov_v / 2);
    proj(0, 0) = t / aspect;
    proj(1, 1) = t;
    proj(2, 2) = -(far_plane + near_plane) / (far_plane - near_plane);
    proj(2, 3) = -2.0 * far_plane * near_plane / (far_plane - near_plane);
    proj(3, 2) = -1.0;
  }
  // Zoom magnifies the image about the fit centre (a 2-D scale of the clip coordinates).
  proj.row(0) *= zoom;
  proj.row(1) *= zoom;
  cam.view_d = view;
  cam.projection_d = proj;
  cam.view = view.cast<float>();
  cam.projection = proj.cast<float>();
  return cam;
}

Eigen::Vector3d any_perpendicular(const Eigen::Vector3d& d) {
  const Eigen::Vector3d a = std::abs(d.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  return d.cross(a).normalized();
}

void append_wire(const SceneWire& w, const Eigen::Vector3d& centre, int sides, std::vector<Vertex>& verts,
                 std::vector<std::uint32_t>& indices) {
  if (w.joints_mm.size() < 2) return;
  auto colour_of = [&](std::size_t seg) { return w.segment_colours.empty() ? w.colour : w.segment_colours[seg]; };
  const double r = w.radius_mm;
  for (std::size_t s = 0; s + 1 < w.joints_mm.size(); ++s) {
    const Eigen::Vector3d a = w.joints_mm[s] - centre, b = w.joints_mm[s + 1] - centre;
    const Eigen::Vector3d d = b - a;
    if (d.norm() < 1e-12) continue;
    const Eigen::Vector3d axis = d.normalized();
    const Eigen::Vector3d e1 = any_perpendicular(axis), e2 = axis.cross(e1);
    const auto base = static_cast<std::uint32_t>(verts.size());
    for (int k = 0; k < sides; ++k) {
      const double phi = 2 * kPi * k / sides;
      const Eigen::Vector3d n = std::cos(phi) * e1 + std::sin(phi) * e2;
      Vertex v0{}, v1{};
      set_vertex(v0, a + r * n, n, colour_of(s), 1.0);
      set_vertex(v1, b + r * n, n, colour_of(s), 1.0);
      verts.push_back(v0);
      verts.push_back(v1);
    }
    for (int k = 0; k < sides; ++k) {
      const std::uint32_t i0 = base + 2 * k, i1 = base + 2 * ((k + 1) % sides);
      indices.insert(indices.end(), {i0, i1, i0 + 1, i0 + 1, i1, i1 + 1});
    }
  }
  // Spheres at the joints close the gaps between segments of different directions.
  const int rings = std::max(3, sides / 2);
  for (std::size_t j = 0; j < w.joints_mm.size(); ++j) {
    const Colour c = colour_of(std::min(j, w.joints_mm.size() - 2));
    const Eigen::Vector3d p = w.joints_mm[j] - centre;
    const auto base = static_cast<std::uint32_t>(verts.size());
    for (int i = 0; i <= rings; ++i) {
      const double theta = kPi * i / rings;
      for (int k = 0; k <= sides; ++k) {
        const double phi = 2 * kPi * k / sides;
        const Eigen::Vector3d n(std::sin(theta) * std::cos(phi), std::sin(theta) * std::sin(phi), std::cos(theta));
        Vertex v{};
        set_vertex(v, p + r * n, n, c, 1.0);
        verts.push_back(v);
      }
    }
    for (int i = 0; i < rings; ++i) {
      for (int k = 0; k < sides; ++k) {
        const std::uint32_t a = base + i * (sides + 1) + k, b = a + sides + 1;
        indices.insert(indices.end(), {a, b, a + 1, a + 1, b, b + 1});
      }
    }
  }
}

// ---------------------------------------------------------------------------------------------
// GL objects

const char* kLitVertex = R"(#version 450 core
layout(location = 0) in vec3 position;
layout(location = 1) in vec3 normal;
layout(location = 2) in vec4 colour;
uniform mat4 view;
uniform mat4 projection;
out vec3 eye_position;
out vec3 eye_normal;
out vec4 vertex_colour;
void main() {
  vec4 p = view * vec4(position, 1.0);
  eye_position = p.xyz;
  eye_normal = mat3(view) * normal;
  vertex_colour = colour;
  gl_Position = projection * p;
}
)";

const char* kLitFragment = R"(#version 450 core
in vec3 eye_position;
in vec3 eye_normal;
in vec4 vertex_colour;
uniform bool perspective;
uniform float rim_opacity;   // extra opacity at grazing angles (silhouettes of the wall)
uniform float specular;
out vec4 fragment_colour;
void main() {
  vec3 V = perspective ? normalize(-eye_position) : vec3(0.0, 0.0, 1.0);
  vec3 N = length(eye_normal) > 1e-8 ? normalize(eye_normal) : V;
  if (dot(N, V) < 0.0) N = -N;
  vec3 L = normalize(V + vec3(-0.35, 0.45, 0.0));
  float diffuse = max(dot(N, L), 0.0);
  float highlight = pow(max(dot(N, normalize(L + V)), 0.0), 40.0);
  vec3 c = vertex_colour.rgb * (0.35 + 0.65 * diffuse) + vec3(specular * highlight);
  float grazing = 1.0 - abs(dot(N, V));
  float alpha = clamp(vertex_colour.a + rim_opacity * grazing * grazing, 0.0, 1.0);
  fragment_colour = vec4(c, alpha);
}
)";

const char* kLineVertex = R"(#version 450 core
layout(location = 0) in vec3 position;
layout(location = 2) in vec4 colour;
uniform mat4 view;
uniform mat4 projection;
out vec4 line_colour;
void main() {
  line_colour = colour;
  gl_Position = projection * (view * vec4(position, 1.0));
}
)";

// Core profile lines are 1 px wide: widen each line into a screen-space quad.
const char* kLineGeometry = R"(#version 450 core
layout(lines) in;
layout(triangle_strip, max_vertices = 4) out;
in vec4 line_colour[];
out vec4 quad_colour;
uniform vec2 viewport_px;
uniform float width_px;
void main() {
  vec4 a = gl_in[0].gl_Position, b = gl_in[1].gl_Position;
  if (a.w <= 0.0 || b.w <= 0.0) return;
  vec2 sa = a.xy / a.w * viewport_px, sb = b.xy / b.w * viewport_px;
  vec2 d = sb - sa;
  d = length(d) > 1e-6 ? normalize(d) : vec2(1.0, 0.0);
  vec2 n = vec2(-d.y, d.x) * width_px / viewport_px;
  vec2 e = d * 0.5 * width_px / viewport_px;  // half-width caps join consecutive segments
  quad_colour = line_colour[0]; gl_Position = vec4((a.xy / a.w - e + n) * a.w, a.z, a.w); EmitVertex();
  quad_colour = line_colour[0]; gl_Position = vec4((a.xy / a.w - e - n) * a.w, a.z, a.w); EmitVertex();
  quad_colour = line_colour[1]; gl_Position = vec4((b.xy / b.w + e + n) * b.w, b.z, b.w); EmitVertex();
  quad_colour = line_colour[1]; gl_Position = vec4((b.xy / b.w + e - n) * b.w, b.z, b.w); EmitVertex();
  EndPrimitive();
}
)";

const char* kLineFragment = R"(#version 450 core
in vec4 quad_colour;
out vec4 fragment_colour;
void main() { fragment_colour = quad_colour; }
)";

struct Buffers {
  GLuint vao = 0, vbo = 0, ebo = 0;
  GLsizei index_count = 0;
  Buffers() = default;
  Buffers(const Buffers&) = delete;
  Buffers& operator=(const Buffers&) = delete;
  ~Buffers() {
    if (ebo) glDeleteBuffers(1, &ebo);
    if (vbo) glDeleteBuffers(1, &vbo);
    if (vao) glDeleteVertexArrays(1, &vao);
  }
  // Creates the objects on the first call; later calls replace the data (per-frame wires).
  void upload(const std::vector<Vertex>& verts, const std::vector<std::uint32_t>& indices) {
    const bool fresh = vao == 0;
    if (fresh) {
      glCreateVertexArrays(1, &vao);
      glCreateBuffers(1, &vbo);
      glCreateBuffers(1, &ebo);
    }
    glNamedBufferData(vbo, static_cast<GLsizeiptr>(std::max<std::size_t>(verts.size(), 1) * sizeof(Vertex)),
                      verts.empty() ? nullptr : verts.data(), fresh ? GL_STATIC_DRAW : GL_DYNAMIC_DRAW);
    set_indices(indices);
    if (!fresh) return;
    glVertexArrayVertexBuffer(vao, 0, vbo, 0, sizeof(Vertex));
    glVertexArrayElementBuffer(vao, ebo);
    const GLuint offsets[3] = {offsetof(Vertex, position), offsetof(Vertex, normal), offsetof(Vertex, colour)};
    const GLint sizes[3] = {3, 3, 4};
    for (GLuint a = 0; a < 3; ++a) {
      glEnableVertexArrayAttrib(vao, a);
      glVertexArrayAttribFormat(vao, a, sizes[a], GL_FLOAT, GL_FALSE, offsets[a]);
      glVertexArrayAttribBinding(vao, a, 0);
    }
  }
  void set_indices(const std::vector<std::uint32_t>& indices) {
    glNamedBufferData(ebo, static_cast<GLsizeiptr>(std::max<std::size_t>(indices.size(), 1) * sizeof(std::uint32_t)),
                      indices.empty() ? nullptr : indices.data(), GL_DYNAMIC_DRAW);
    index_count = static_cast<GLsizei>(indices.size());
  }
};

struct Programs {
  GLuint lit = 0, line = 0;
  Programs() {
    lit = link_program({{ShaderStage::Vertex, kLitVertex}, {ShaderStage::Fragment, kLitFragment}}, "render: lit surface");
    line = link_program({{ShaderStage::Vertex, kLineVertex},
                         {ShaderStage::Geometry, kLineGeometry},
                         {ShaderStage::Fragment, kLineFragment}},
                        "render: wide lines");
  }
  Programs(const Programs&) = delete;
  Programs& operator=(const Programs&) = delete;
  ~Programs() {
    delete_program(lit);
    delete_program(line);
  }
};

void set_camera_uniforms(GLuint program, const Camera& cam) {
  glProgramUniformMatrix4fv(program, glGetUniformLocation(program, "view"), 1, GL_FALSE, cam.view.data());
  glProgramUniformMatrix4fv(program, glGetUniformLocation(program, "projection"), 1, GL_FALSE, cam.projection.data());
}

void check_view(const View& v, const std::string& field) {
  if (!finite(v.direction) || v.direction.norm() < 1e-12) throw InvalidInputError(field, "direction is zero or not finite");
  if (!finite(v.up) || v.direction.normalized().cross(v.up).norm() < 1e-9 * std::max(1.0, v.up.norm())) {
    throw InvalidInputError(field, "up is zero or parallel to direction");
  }
  if (v.perspective && !(v.field_of_view_rad > 0.01 && v.field_of_view_rad < 3.0)) {
    throw InvalidInputError(field, "field_of_view_rad must be in (0.01, 3)");
  }
}

// Fluoroscopy, pass 1: into an RG32F target with additive blending, R sums the signed eye depth
// of the wall fragments (+ where the ray leaves a closed surface, - where it enters: the sum is
// the lumen thickness along the ray up to its sign, which depends only on the winding), G counts
// wire surface layers.
const char* kThicknessVertex = R"(#version 450 core
layout(location = 0) in vec3 position;
uniform mat4 view;
uniform mat4 projection;
out float eye_depth;
void main() {
  vec4 p = view * vec4(position, 1.0);
  eye_depth = -p.z;
  gl_Position = projection * p;
}
)";

const char* kThicknessFragment = R"(#version 450 core
in float eye_depth;
uniform int wire;
out vec2 value;
void main() {
  value = wire != 0 ? vec2(0.0, 1.0) : vec2(gl_FrontFacing ? -eye_depth : eye_depth, 0.0);
}
)";

// Pass 2: a full-viewport triangle turns the sums into attenuated intensity.
const char* kCompositeVertex = R"(#version 450 core
void main() {
  vec2 p = vec2((gl_VertexID == 1) ? 3.0 : -1.0, (gl_VertexID == 2) ? 3.0 : -1.0);
  gl_Position = vec4(p, 0.0, 1.0);
}
)";

const char* kCompositeFragment = R"(#version 450 core
uniform sampler2D sums;
uniform ivec2 origin;
uniform int scale;
uniform float mu_vessel;
uniform float mu_wire;
uniform vec3 bright;
out vec4 fragment_colour;
void main() {
  vec2 t = texelFetch(sums, (ivec2(gl_FragCoord.xy) - origin) / scale, 0).rg;
  float intensity = exp(-mu_vessel * abs(t.r) - mu_wire * t.g);
  fragment_colour = vec4(bright * intensity, 1.0);
}
)";

struct LineBatch {
  Buffers buffers;
  double width_px = 1;
};

// Transparent meshes: one vertex buffer each with smooth normals; indices re-sorted per view.
struct MeshBatch {
  Buffers buffers;
  std::vector<Eigen::Vector3f> centroids;
  std::vector<std::array<std::int32_t, 3>> faces;
  // The camera the current index order was sorted for (skip re-sorting an unchanged view).
  bool sorted = false;
  bool sorted_perspective = false;
  Eigen::Vector3f sorted_forward{0, 0, 0}, sorted_eye{0, 0, 0};
};

}  // namespace

struct SceneRenderer::Impl {
  Programs programs;
  GLuint thickness = 0, composite = 0, empty_vao = 0;
  GLuint sums_fbo = 0, sums_texture = 0;
  int sums_w = 0, sums_h = 0;
  Bounds bounds;
  Eigen::Vector3d centre{0, 0, 0};
  int tube_sides = 16;
  std::vector<SceneWire> wires;
  Buffers wire_buffers;
  std::vector<std::unique_ptr<LineBatch>> lines;
  std::vector<std::unique_ptr<MeshBatch>> meshes;
  std::vector<std::uint32_t> order;
  std::vector<float> keys;
  std::vector<std::uint32_t> indices;

  Impl() {
    thickness = link_program({{ShaderStage::Vertex, kThicknessVertex}, {ShaderStage::Fragment, kThicknessFragment}},
                             "render: fluoroscopy thickness");
    composite = link_program({{ShaderStage::Vertex, kCompositeVertex}, {ShaderStage::Fragment, kCompositeFragment}},
                             "render: fluoroscopy composite");
    glCreateVertexArrays(1, &empty_vao);
  }
  ~Impl() {
    release_sums();
    if (empty_vao) glDeleteVertexArrays(1, &empty_vao);
    delete_program(thickness);
    delete_program(composite);
  }
  void release_sums() {
    if (sums_fbo) glDeleteFramebuffers(1, &sums_fbo);
    if (sums_texture) glDeleteTextures(1, &sums_texture);
    sums_fbo = sums_texture = 0;
    sums_w = sums_h = 0;
  }
  void ensure_sums(int w, int h) {
    if (sums_fbo && sums_w == w && sums_h == h) return;
    release_sums();
    glCreateTextures(GL_TEXTURE_2D, 1, &sums_texture);
    glTextureStorage2D(sums_texture, 1, GL_RG32F, w, h);
    glTextureParameteri(sums_texture, GL_TEXTURE_MIN_FILTER, GL_NEAREST);
    glTextureParameteri(sums_texture, GL_TEXTURE_MAG_FILTER, GL_NEAREST);
    glCreateFramebuffers(1, &sums_fbo);
    glNamedFramebufferTexture(sums_fbo, GL_COLOR_ATTACHMENT0, sums_texture, 0);
    if (glCheckNamedFramebufferStatus(sums_fbo, GL_FRAMEBUFFER) != GL_FRAMEBUFFER_COMPLETE) {
      release_sums();
      throw GlUnavailableError("render: the RG32F fluoroscopy framebuffer is incomplete");
    }
    sums_w = w;
    sums_h = h;
  }
  void upload_wires() {
    std::vector<Vertex> verts;
    std::vector<std::uint32_t> idx;
    for (const auto& wire : wires) append_wire(wire, centre, tube_sides, verts, idx);
    wire_buffers.upload(verts, idx);
  }
  void sort_mesh(MeshBatch& batch, const Camera& cam) {
    const Eigen::Vector3f forward = cam.forward.cast<float>();
    const Eigen::Vector3f eye = cam.eye.cast<float>();
    if (batch.sorted && batch.sorted_perspective == cam.perspective && batch.sorted_forward == forward &&
        (!cam.perspective || batch.sorted_eye == eye)) {
      return;
    }
    const std::size_t n = batch.centroids.size();
    keys.resize(n);
    for (std::size_t i = 0; i < n; ++i) {
      keys[i] = cam.perspective ? (batch.centroids[i] - eye).squaredNorm() : batch.centroids[i].dot(forward);
    }
    order.resize(n);
    std::iota(order.begin(), order.end(), 0u);
    std::sort(order.begin(), order.end(), [&](std::uint32_t a, std::uint32_t b) { return keys[a] > keys[b]; });
    indices.clear();
    indices.reserve(3 * n);
    for (std::uint32_t f : order) {
      for (int k = 0; k < 3; ++k) indices.push_back(static_cast<std::uint32_t>(batch.faces[f][k]));
    }
    batch.buffers.set_indices(indices);
    batch.sorted = true;
    batch.sorted_perspective = cam.perspective;
    batch.sorted_forward = forward;
    batch.sorted_eye = eye;
  }
};

void validate_scene(const Scene& scene) { validate_and_bound(scene); }

SceneRenderer::SceneRenderer() : impl_(std::make_unique<Impl>()) {}
SceneRenderer::~SceneRenderer() = default;

const std::vector<SceneWire>& SceneRenderer::wires() const { return impl_->wires; }

void SceneRenderer::set_scene(const Scene& scene, int tube_sides) {
  if (tube_sides < 3 || tube_sides > 256) throw InvalidInputError("tube_sides", "must be 3..256");
  Impl& m = *impl_;
  m.bounds = validate_and_bound(scene);
  m.centre = m.bounds.empty() ? Eigen::Vector3d::Zero() : Eigen::Vector3d(0.5 * (m.bounds.min + m.bounds.max));
  m.tube_sides = tube_sides;
  m.wires = scene.wires;
  m.upload_wires();

  m.lines.clear();
  for (const auto& c : scene.centerlines) {
    std::vector<Vertex> verts;
    std::vector<std::uint32_t> idx;
    for (const auto& node : c.centerline.nodes) {
      Vertex v{};
      set_vertex(v, node.position_mm - m.centre, Eigen::Vector3d::Zero(), c.colour, 1.0);
      verts.push_back(v);
    }
    for (const auto& br : c.centerline.branches) {
      for (std::size_t i = 0; i + 1 < br.nodes.size(); ++i) {
        idx.push_back(static_cast<std::uint32_t>(br.nodes[i]));
        idx.push_back(static_cast<std::uint32_t>(br.nodes[i + 1]));
      }
    }
    auto batch = std::make_unique<LineBatch>();
    batch->buffers.upload(verts, idx);
    batch->width_px = c.line_width_px;
    m.lines.push_back(std::move(batch));
  }

  m.meshes.clear();
  for (const auto& sm : scene.meshes) {
    if (sm.opacity <= 0.0 || sm.mesh.faces.empty()) continue;
    std::vector<Eigen::Vector3d> normals(sm.mesh.vertices.size(), Eigen::Vector3d::Zero());
    auto batch = std::make_unique<MeshBatch>();
    batch->faces.reserve(sm.mesh.faces.size());
    for (const auto& f : sm.mesh.faces) {
      const auto& a = sm.mesh.vertices[f[0]];
      const auto& b = sm.mesh.vertices[f[1]];
      const auto& c = sm.mesh.vertices[f[2]];
      const Eigen::Vector3d n = (b - a).cross(c - a);  // area-weighted
      for (int k = 0; k < 3; ++k) normals[f[k]] += n;
      batch->centroids.push_back(((a + b + c) / 3.0 - m.centre).cast<float>());
      batch->faces.push_back({static_cast<std::int32_t>(f[0]), static_cast<std::int32_t>(f[1]),
                              static_cast<std::int32_t>(f[2])});
    }
    std::vector<Vertex> verts(sm.mesh.vertices.size());
    for (std::size_t i = 0; i < verts.size(); ++i) {
      const double len = normals[i].norm();
      set_vertex(verts[i], sm.mesh.vertices[i] - m.centre,
                 len > 0 ? Eigen::Vector3d(normals[i] / len) : Eigen::Vector3d::Zero(), sm.colour,
                 std::clamp(sm.opacity, 0.0, 1.0));
    }
    batch->buffers.upload(verts, {});
    m.meshes.push_back(std::move(batch));
  }
}

void SceneRenderer::set_wires(const std::vector<SceneWire>& wires) {
  Scene only;
  only.wires = wires;
  validate_and_bound(only);
  impl_->wires = wires;
  impl_->upload_wires();
}

CameraMatrices SceneRenderer::camera(const View& view, double aspect, double margin_fraction, double zoom) const {
  check_view(view, "view");
  if (!(aspect > 0) || !std::isfinite(aspect)) throw InvalidInputError("aspect", "must be positive");
  if (!(margin_fraction >= 0.0 && margin_fraction < 0.5)) throw InvalidInputError("margin_fraction", "must be in [0, 0.5)");
  if (!(zoom > 0) || !std::isfinite(zoom)) throw InvalidInputError("zoom", "must be positive");
  const Camera cam = make_camera(view, impl_->bounds, impl_->centre, aspect, margin_fraction, zoom);
  CameraMatrices out;
  out.view = cam.view_d;
  out.projection = cam.projection_d;
  out.centre = impl_->centre;
  out.perspective = cam.perspective;
  return out;
}

void SceneRenderer::draw(const View& view, const Viewport& vp, const DrawOptions& options) {
  check_view(view, "view");
  if (vp.width <= 0 || vp.height <= 0) throw InvalidInputError("viewport", "width and height must be positive");
  if (!(options.margin_fraction >= 0.0 && options.margin_fraction < 0.5))
    throw InvalidInputError("DrawOptions.margin_fraction", "must be in [0, 0.5)");
  if (!(options.zoom > 0) || !std::isfinite(options.zoom)) throw InvalidInputError("DrawOptions.zoom", "must be positive");
  Impl& m = *impl_;
  const double aspect = double(vp.width) / vp.height;
  const Camera cam = make_camera(view, m.bounds, m.centre, aspect, options.margin_fraction, options.zoom);
  Programs& programs = m.programs;

  glViewport(vp.x, vp.y, vp.width, vp.height);
  if (options.clear) {
    glEnable(GL_SCISSOR_TEST);
    glScissor(vp.x, vp.y, vp.width, vp.height);
    glClearColor(static_cast<float>(options.background.r), static_cast<float>(options.background.g),
                 static_cast<float>(options.background.b), 1.0f);
    glClearDepth(1.0);
    glDepthMask(GL_TRUE);
    glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
    glDisable(GL_SCISSOR_TEST);
  }

  glEnable(GL_DEPTH_TEST);
  glDepthFunc(GL_LESS);
  glDepthMask(GL_TRUE);
  glDisable(GL_BLEND);
  glDisable(GL_CULL_FACE);

  glUseProgram(programs.lit);
  set_camera_uniforms(programs.lit, cam);
  glProgramUniform1i(programs.lit, glGetUniformLocation(programs.lit, "perspective"), cam.perspective ? 1 : 0);
  glProgramUniform1f(programs.lit, glGetUniformLocation(programs.lit, "rim_opacity"), 0.0f);
  glProgramUniform1f(programs.lit, glGetUniformLocation(programs.lit, "specular"), 0.25f);
  if (m.wire_buffers.index_count > 0) {
    glBindVertexArray(m.wire_buffers.vao);
    glDrawElements(GL_TRIANGLES, m.wire_buffers.index_count, GL_UNSIGNED_INT, nullptr);
  }

  glUseProgram(programs.line);
  set_camera_uniforms(programs.line, cam);
  glProgramUniform2f(programs.line, glGetUniformLocation(programs.line, "viewport_px"), float(vp.width),
                     float(vp.height));
  for (const auto& batch : m.lines) {
    if (batch->buffers.index_count == 0) continue;
    glProgramUniform1f(programs.line, glGetUniformLocation(programs.line, "width_px"),
                       static_cast<float>(batch->width_px * options.pixel_scale));
    glBindVertexArray(batch->buffers.vao);
    glDrawElements(GL_LINES, batch->buffers.index_count, GL_UNSIGNED_INT, nullptr);
  }

  // The wall: back to front over the opaque image, depth-tested but not depth-writing.
  glEnable(GL_BLEND);
  glBlendFuncSeparate(GL_SRC_ALPHA, GL_ONE_MINUS_SRC_ALPHA, GL_ONE, GL_ONE_MINUS_SRC_ALPHA);
  glDepthMask(GL_FALSE);
  glUseProgram(programs.lit);
  glProgramUniform1f(programs.lit, glGetUniformLocation(programs.lit, "rim_opacity"), 0.35f);
  glProgramUniform1f(programs.lit, glGetUniformLocation(programs.lit, "specular"), 0.1f);
  for (const auto& batch : m.meshes) {
    m.sort_mesh(*batch, cam);
    glBindVertexArray(batch->buffers.vao);
    glDrawElements(GL_TRIANGLES, batch->buffers.index_count, GL_UNSIGNED_INT, nullptr);
  }
  glDepthMask(GL_TRUE);
  glDisable(GL_BLEND);
  glDisable(GL_DEPTH_TEST);
  glBindVertexArray(0);
  glUseProgram(0);
}

void SceneRenderer::draw_fluoroscopy(const View& view_in, const Viewport& vp, const FluoroscopyOptions& options) {
  check_view(view_in, "view");
  if (vp.width <= 0 || vp.height <= 0) throw InvalidInputError("viewport", "width and height must be positive");
  if (!(options.margin_fraction >= 0.0 && options.margin_fraction < 0.5))
    throw InvalidInputError("FluoroscopyOptions.margin_fraction", "must be in [0, 0.5)");
  if (!(options.zoom > 0) || !std::isfinite(options.zoom)) throw InvalidInputError("FluoroscopyOptions.zoom", "must be positive");
  if (!std::isfinite(options.vessel_attenuation_per_mm) || !std::isfinite(options.wire_attenuation))
    throw InvalidInputError("FluoroscopyOptions", "attenuations must be finite");
  if (options.downsample < 1 || options.downsample > 4) throw InvalidInputError("FluoroscopyOptions.downsample", "must be 1..4");
  Impl& m = *impl_;
  View view = view_in;
  view.perspective = false;
  const double aspect = double(vp.width) / vp.height;
  const Camera cam = make_camera(view, m.bounds, m.centre, aspect, options.margin_fraction, options.zoom);

  GLint target = 0;
  glGetIntegerv(GL_DRAW_FRAMEBUFFER_BINDING, &target);
  const int scale = options.downsample;
  const int sw = (vp.width + scale - 1) / scale, sh = (vp.height + scale - 1) / scale;
  m.ensure_sums(sw, sh);
  glBindFramebuffer(GL_DRAW_FRAMEBUFFER, m.sums_fbo);
  glViewport(0, 0, sw, sh);
  const float zero[4] = {0, 0, 0, 0};
  glClearNamedFramebufferfv(m.sums_fbo, GL_COLOR, 0, zero);
  glDisable(GL_DEPTH_TEST);
  glDisable(GL_CULL_FACE);
  glEnable(GL_BLEND);
  glBlendEquation(GL_FUNC_ADD);
  glBlendFunc(GL_ONE, GL_ONE);
  glUseProgram(m.thickness);
  set_camera_uniforms(m.thickness, cam);
  const GLint wire_loc = glGetUniformLocation(m.thickness, "wire");
  glProgramUniform1i(m.thickness, wire_loc, 0);
  for (const auto& batch : m.meshes) {
    // Order does not matter for a sum; the buffer holds whatever order the 3-D view last sorted.
    if (batch->buffers.index_count == 0) m.sort_mesh(*batch, cam);
    glBindVertexArray(batch->buffers.vao);
    glDrawElements(GL_TRIANGLES, batch->buffers.index_count, GL_UNSIGNED_INT, nullptr);
  }
  glProgramUniform1i(m.thickness, wire_loc, 1);
  if (m.wire_buffers.index_count > 0) {
    glBindVertexArray(m.wire_buffers.vao);
    glDrawElements(GL_TRIANGLES, m.wire_buffers.index_count, GL_UNSIGNED_INT, nullptr);
  }
  glDisable(GL_BLEND);

  glBindFramebuffer(GL_DRAW_FRAMEBUFFER, static_cast<GLuint>(target));
  glViewport(vp.x, vp.y, vp.width, vp.height);
  glUseProgram(m.composite);
  glBindTextureUnit(0, m.sums_texture);
  glProgramUniform1i(m.composite, glGetUniformLocation(m.composite, "sums"), 0);
  glProgramUniform2i(m.composite, glGetUniformLocation(m.composite, "origin"), vp.x, vp.y);
  glProgramUniform1i(m.composite, glGetUniformLocation(m.composite, "scale"), scale);
  glProgramUniform1f(m.composite, glGetUniformLocation(m.composite, "mu_vessel"),
                     static_cast<float>(options.vessel_attenuation_per_mm));
  glProgramUniform1f(m.composite, glGetUniformLocation(m.composite, "mu_wire"), static_cast<float>(options.wire_attenuation));
  glProgramUniform3f(m.composite, glGetUniformLocation(m.composite, "bright"), static_cast<float>(options.bright.r),
                     static_cast<float>(options.bright.g), static_cast<float>(options.bright.b));
  glBindVertexArray(m.empty_vao);
  glDrawArrays(GL_TRIANGLES, 0, 3);
  glBindVertexArray(0);
  glBindTextureUnit(0, 0);
  glUseProgram(0);
}

Eigen::Vector3d CameraMatrices::to_ndc(const Eigen::Vector3d& p_world) const {
  const Eigen::Vector4d rel((p_world - centre).x(), (p_world - centre).y(), (p_world - centre).z(), 1.0);
  const Eigen::Vector4d clip = projection * (view * rel);
  return clip.head<3>() / clip.w();
}

void CameraMatrices::ray(double ndc_x, double ndc_y, Eigen::Vector3d& origin, Eigen::Vector3d& direction) const {
  const Eigen::Matrix4d inverse = (projection * view).inverse();
  auto unproject = [&](double z) {
    const Eigen::Vector4d h = inverse * Eigen::Vector4d(ndc_x, ndc_y, z, 1.0);
    return Eigen::Vector3d(h.head<3>() / h.w() + centre);
  };
  origin = unproject(-1.0);
  direction = (unproject(1.0) - origin).normalized();
}

View c_arm_view(double lao_rad, double cranial_rad) {
  if (!std::isfinite(lao_rad) || !std::isfinite(cranial_rad))
    throw InvalidInputError("c_arm_view", "angles must be finite");
  // Detector position on the unit sphere about the patient: anterior is -y, left is +x.
  const Eigen::Vector3d detector(std::sin(lao_rad) * std::cos(cranial_rad), -std::cos(lao_rad) * std::cos(cranial_rad),
                                 std::sin(cranial_rad));
  View v;
  v.direction = -detector;
  v.up = {0, 0, 1};
  // Near +-90 degrees cranial/caudal superior is along the beam: the image's up turns posterior.
  if (v.direction.cross(v.up).norm() < 1e-3) v.up = {0, cranial_rad > 0 ? 1.0 : -1.0, 0};
  v.perspective = false;
  char caption[64];
  std::snprintf(caption, sizeof caption, "%s %.0f, %s %.0f", lao_rad >= 0 ? "LAO" : "RAO", std::abs(lao_rad) * 180 / kPi,
                cranial_rad >= 0 ? "CRA" : "CAU", std::abs(cranial_rad) * 180 / kPi);
  v.caption = caption;
  return v;
}

}  // namespace gwsim::render
