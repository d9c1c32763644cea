#include "gl_headers.h"

#include <gwsim/core/error.h>
#include <gwsim/core/file_util.h>
#include <gwsim/render/gl_context.h>
#include <gwsim/render/render.h>

#include <Eigen/Geometry>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cstddef>
#include <cstdio>
#include <cmath>
#include <limits>
#include <numeric>
#include <ostream>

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

void validate_options(const RenderOptions& o) {
  if (o.width_px <= 0 || o.height_px <= 0) throw InvalidInputError("RenderOptions.width_px/height_px", "must be positive");
  if (o.views.empty()) throw InvalidInputError("RenderOptions.views", "at least one view is needed");
  if (o.supersample < 1 || o.supersample > 4) throw InvalidInputError("RenderOptions.supersample", "must be 1..4");
  if (o.tube_sides < 3 || o.tube_sides > 256) throw InvalidInputError("RenderOptions.tube_sides", "must be 3..256");
  if (o.columns < 0) throw InvalidInputError("RenderOptions.columns", "must be >= 0");
  if (!(o.margin_fraction >= 0.0 && o.margin_fraction < 0.5)) {
    throw InvalidInputError("RenderOptions.margin_fraction", "must be in [0, 0.5)");
  }
  if (static_cast<long long>(o.width_px) * o.supersample > 16384 ||
      static_cast<long long>(o.height_px) * o.supersample > 16384) {
    throw InvalidInputError("RenderOptions.width_px/height_px", "view larger than 16384 px (times supersample)");
  }
  const int columns = o.columns > 0 ? o.columns : static_cast<int>(std::ceil(std::sqrt(double(o.views.size()))));
  const int rows = static_cast<int>((o.views.size() + columns - 1) / columns);
  if (static_cast<long long>(o.width_px) * columns * o.height_px * rows > (1LL << 28)) {
    throw InvalidInputError("RenderOptions", "output image larger than 2^28 pixels");
  }
  check_colour(o.background, "RenderOptions.background");
  check_colour(o.caption_colour, "RenderOptions.caption_colour");
  for (std::size_t i = 0; i < o.views.size(); ++i) {
    const auto& v = o.views[i];
    const std::string field = "RenderOptions.views[" + std::to_string(i) + "]";
    if (!finite(v.direction) || v.direction.norm() < 1e-12) throw InvalidInputError(field, "direction is zero or not finite");
    if (!finite(v.up) || v.direction.normalized().cross(v.up).norm() < 1e-9 * std::max(1.0, v.up.norm())) {
      throw InvalidInputError(field, "up is zero or parallel to direction");
    }
    if (v.perspective && !(v.field_of_view_rad > 0.01 && v.field_of_view_rad < 3.0)) {
      throw InvalidInputError(field, "field_of_view_rad must be in (0.01, 3)");
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Geometry built on the CPU (positions relative to the scene centre, which keeps floats precise)

struct Camera {
  Eigen::Matrix4f view = Eigen::Matrix4f::Identity();
  Eigen::Matrix4f projection = Eigen::Matrix4f::Identity();
  Eigen::Vector3d forward{0, 0, -1};
  Eigen::Vector3d eye{0, 0, 0};  // perspective only (relative to the centre)
  bool perspective = false;
};

Camera make_camera(const View& v, const Bounds& bounds, const Eigen::Vector3d& centre, double aspect, double margin) {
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
  void upload(const std::vector<Vertex>& verts, const std::vector<std::uint32_t>& indices) {
    glCreateVertexArrays(1, &vao);
    glCreateBuffers(1, &vbo);
    glCreateBuffers(1, &ebo);
    glNamedBufferData(vbo, static_cast<GLsizeiptr>(std::max<std::size_t>(verts.size(), 1) * sizeof(Vertex)),
                      verts.empty() ? nullptr : verts.data(), GL_STATIC_DRAW);
    set_indices(indices);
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

struct Framebuffer {
  GLuint fbo = 0, colour = 0, depth = 0;
  Framebuffer(int w, int h) {
    glCreateFramebuffers(1, &fbo);
    glCreateRenderbuffers(1, &colour);
    glCreateRenderbuffers(1, &depth);
    glNamedRenderbufferStorage(colour, GL_RGBA8, w, h);
    glNamedRenderbufferStorage(depth, GL_DEPTH_COMPONENT24, w, h);
    glNamedFramebufferRenderbuffer(fbo, GL_COLOR_ATTACHMENT0, GL_RENDERBUFFER, colour);
    glNamedFramebufferRenderbuffer(fbo, GL_DEPTH_ATTACHMENT, GL_RENDERBUFFER, depth);
    if (glCheckNamedFramebufferStatus(fbo, GL_FRAMEBUFFER) != GL_FRAMEBUFFER_COMPLETE) {
      release();
      throw GlUnavailableError("render: the " + std::to_string(w) + "x" + std::to_string(h) +
                               " RGBA8 + depth framebuffer is incomplete");
    }
  }
  Framebuffer(const Framebuffer&) = delete;
  Framebuffer& operator=(const Framebuffer&) = delete;
  ~Framebuffer() { release(); }
  void release() {
    if (fbo) glDeleteFramebuffers(1, &fbo);
    if (colour) glDeleteRenderbuffers(1, &colour);
    if (depth) glDeleteRenderbuffers(1, &depth);
    fbo = colour = depth = 0;
  }
};

void set_camera_uniforms(GLuint program, const Camera& cam) {
  glProgramUniformMatrix4fv(program, glGetUniformLocation(program, "view"), 1, GL_FALSE, cam.view.data());
  glProgramUniformMatrix4fv(program, glGetUniformLocation(program, "projection"), 1, GL_FALSE, cam.projection.data());
}

// Restores the caller's current EGL context (e.g. a collision detector's) when a render ends.
struct CurrentContextGuard {
  EGLDisplay display = eglGetCurrentDisplay();
  EGLContext context = eglGetCurrentContext();
  EGLSurface draw = eglGetCurrentSurface(EGL_DRAW);
  EGLSurface read = eglGetCurrentSurface(EGL_READ);
  ~CurrentContextGuard() {
    if (context != EGL_NO_CONTEXT) eglMakeCurrent(display, draw, read, context);
  }
};

cv::Scalar bgr(const Colour& c) {
  auto q = [](double v) { return std::clamp(v, 0.0, 1.0) * 255.0; };
  return cv::Scalar(q(c.b), q(c.g), q(c.r));
}

}  // namespace

View front_view() {
  View v;
  v.direction = {0, 1, 0};
  v.up = {0, 0, 1};
  v.caption = "front";
  return v;
}
View side_view() {
  View v;
  v.direction = {-1, 0, 0};
  v.up = {0, 0, 1};
  v.caption = "side";
  return v;
}
View top_view() {
  View v;
  v.direction = {0, 0, -1};
  v.up = {0, -1, 0};
  v.caption = "top";
  return v;
}

Colour Image::at(int x, int y) const {
  const std::size_t i = (static_cast<std::size_t>(y) * width + x) * 3;
  return {rgb[i] / 255.0, rgb[i + 1] / 255.0, rgb[i + 2] / 255.0};
}

Colour heat_colour(double t) {
  if (!std::isfinite(t)) t = 0.0;
  t = std::clamp(t, 0.0, 1.0);
  // Piecewise-linear through blue, cyan, green, yellow, red.
  static const Colour stops[5] = {{0.0, 0.0, 1.0}, {0.0, 1.0, 1.0}, {0.0, 0.8, 0.0}, {1.0, 1.0, 0.0}, {1.0, 0.0, 0.0}};
  const double s = t * 4.0;
  const int i = std::min(3, static_cast<int>(s));
  const double u = s - i;
  const Colour& a = stops[i];
  const Colour& b = stops[i + 1];
  return {a.r + (b.r - a.r) * u, a.g + (b.g - a.g) * u, a.b + (b.b - a.b) * u};
}

std::vector<Colour> heat_colours(std::span<const double> values, double lo, double hi) {
  std::vector<Colour> out;
  out.reserve(values.size());
  for (double v : values) out.push_back(heat_colour(hi > lo ? (v - lo) / (hi - lo) : 0.5));
  return out;
}

Image render_scene(const Scene& scene, const RenderOptions& options) {
  validate_options(options);
  const Bounds bounds = validate_and_bound(scene);
  const Eigen::Vector3d centre = bounds.empty() ? Eigen::Vector3d::Zero() : Eigen::Vector3d(0.5 * (bounds.min + bounds.max));

  const int ss = options.supersample;
  const int w = options.width_px * ss, h = options.height_px * ss;
  const double aspect = double(options.width_px) / options.height_px;
  const int columns = options.columns > 0 ? options.columns
                                          : static_cast<int>(std::ceil(std::sqrt(double(options.views.size()))));
  const int rows = static_cast<int>((options.views.size() + columns - 1) / columns);

  CurrentContextGuard restore;
  GlContext context;
  Programs programs;
  Framebuffer framebuffer(w, h);

  // Opaque geometry: wires as tubes, centerlines as lines.
  std::vector<Vertex> wire_verts;
  std::vector<std::uint32_t> wire_indices;
  for (const auto& wire : scene.wires) append_wire(wire, centre, options.tube_sides, wire_verts, wire_indices);
  Buffers wires;
  wires.upload(wire_verts, wire_indices);

  struct LineBatch {
    Buffers buffers;
    float width_px = 1;
  };
  std::vector<std::unique_ptr<LineBatch>> lines;
  for (const auto& c : scene.centerlines) {
    std::vector<Vertex> verts;
    std::vector<std::uint32_t> indices;
    for (const auto& node : c.centerline.nodes) {
      Vertex v{};
      set_vertex(v, node.position_mm - centre, Eigen::Vector3d::Zero(), c.colour, 1.0);
      verts.push_back(v);
    }
    for (const auto& br : c.centerline.branches) {
      for (std::size_t i = 0; i + 1 < br.nodes.size(); ++i) {
        indices.push_back(static_cast<std::uint32_t>(br.nodes[i]));
        indices.push_back(static_cast<std::uint32_t>(br.nodes[i + 1]));
      }
    }
    auto batch = std::make_unique<LineBatch>();
    batch->buffers.upload(verts, indices);
    batch->width_px = static_cast<float>(c.line_width_px * ss);
    lines.push_back(std::move(batch));
  }

  // Transparent meshes: one vertex buffer each with smooth normals; indices re-sorted per view.
  struct MeshBatch {
    Buffers buffers;
    std::vector<Eigen::Vector3f> centroids;
    const TriangleMesh* mesh = nullptr;
  };
  std::vector<std::unique_ptr<MeshBatch>> meshes;
  for (const auto& m : scene.meshes) {
    if (m.opacity <= 0.0 || m.mesh.faces.empty()) continue;
    std::vector<Eigen::Vector3d> normals(m.mesh.vertices.size(), Eigen::Vector3d::Zero());
    auto batch = std::make_unique<MeshBatch>();
    batch->mesh = &m.mesh;
    for (const auto& f : m.mesh.faces) {
      const auto& a = m.mesh.vertices[f[0]];
      const auto& b = m.mesh.vertices[f[1]];
      const auto& c = m.mesh.vertices[f[2]];
      const Eigen::Vector3d n = (b - a).cross(c - a);  // area-weighted
      for (int k = 0; k < 3; ++k) normals[f[k]] += n;
      batch->centroids.push_back(((a + b + c) / 3.0 - centre).cast<float>());
    }
    std::vector<Vertex> verts(m.mesh.vertices.size());
    for (std::size_t i = 0; i < verts.size(); ++i) {
      const double len = normals[i].norm();
      set_vertex(verts[i], m.mesh.vertices[i] - centre, len > 0 ? Eigen::Vector3d(normals[i] / len) : Eigen::Vector3d::Zero(),
                 m.colour, std::clamp(m.opacity, 0.0, 1.0));
    }
    batch->buffers.upload(verts, {});
    meshes.push_back(std::move(batch));
  }

  cv::Mat grid(rows * options.height_px, columns * options.width_px, CV_8UC3, bgr(options.background));
  std::vector<std::uint8_t> pixels(static_cast<std::size_t>(w) * h * 4);
  std::vector<std::uint32_t> order;
  std::vector<float> keys;

  glBindFramebuffer(GL_FRAMEBUFFER, framebuffer.fbo);
  glViewport(0, 0, w, h);
  for (std::size_t vi = 0; vi < options.views.size(); ++vi) {
    const View& view = options.views[vi];
    const Camera cam = make_camera(view, bounds, centre, aspect, options.margin_fraction);
    glClearColor(static_cast<float>(options.background.r), static_cast<float>(options.background.g),
                 static_cast<float>(options.background.b), 1.0f);
    glClearDepth(1.0);
    glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);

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
    if (wires.index_count > 0) {
      glBindVertexArray(wires.vao);
      glDrawElements(GL_TRIANGLES, wires.index_count, GL_UNSIGNED_INT, nullptr);
    }

    glUseProgram(programs.line);
    set_camera_uniforms(programs.line, cam);
    glProgramUniform2f(programs.line, glGetUniformLocation(programs.line, "viewport_px"), float(w), float(h));
    for (const auto& batch : lines) {
      if (batch->buffers.index_count == 0) continue;
      glProgramUniform1f(programs.line, glGetUniformLocation(programs.line, "width_px"), batch->width_px);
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
    const Eigen::Vector3f forward = cam.forward.cast<float>();
    const Eigen::Vector3f eye = cam.eye.cast<float>();
    for (const auto& batch : meshes) {
      const std::size_t n = batch->centroids.size();
      keys.resize(n);
      for (std::size_t i = 0; i < n; ++i) {
        keys[i] = cam.perspective ? (batch->centroids[i] - eye).squaredNorm() : batch->centroids[i].dot(forward);
      }
      order.resize(n);
      std::iota(order.begin(), order.end(), 0u);
      std::sort(order.begin(), order.end(), [&](std::uint32_t a, std::uint32_t b) { return keys[a] > keys[b]; });
      std::vector<std::uint32_t> indices;
      indices.reserve(3 * n);
      for (std::uint32_t f : order) {
        for (int k = 0; k < 3; ++k) indices.push_back(static_cast<std::uint32_t>(batch->mesh->faces[f][k]));
      }
      batch->buffers.set_indices(indices);
      glBindVertexArray(batch->buffers.vao);
      glDrawElements(GL_TRIANGLES, batch->buffers.index_count, GL_UNSIGNED_INT, nullptr);
    }
    glDepthMask(GL_TRUE);
    glDisable(GL_BLEND);

    glPixelStorei(GL_PACK_ALIGNMENT, 1);
    glReadPixels(0, 0, w, h, GL_RGBA, GL_UNSIGNED_BYTE, pixels.data());
    if (const GLenum err = glGetError(); err != GL_NO_ERROR) {
      char code[16];
      std::snprintf(code, sizeof code, "0x%04x", static_cast<unsigned>(err));
      throw GlUnavailableError(std::string("render: OpenGL error ") + code + " while drawing view " + std::to_string(vi));
    }
    cv::Mat rgba(h, w, CV_8UC4, pixels.data());
    cv::Mat flipped, bgr_image, tile;
    cv::flip(rgba, flipped, 0);  // GL rows run bottom to top
    cv::cvtColor(flipped, bgr_image, cv::COLOR_RGBA2BGR);
    if (ss > 1) {
      cv::resize(bgr_image, tile, cv::Size(options.width_px, options.height_px), 0, 0, cv::INTER_AREA);
    } else {
      tile = bgr_image;
    }
    if (!view.caption.empty()) {
      int baseline = 0;
      const cv::Size text = cv::getTextSize(view.caption, cv::FONT_HERSHEY_SIMPLEX, options.caption_scale, 1, &baseline);
      cv::putText(tile, view.caption, cv::Point(8, 8 + text.height), cv::FONT_HERSHEY_SIMPLEX, options.caption_scale,
                  bgr(options.caption_colour), 1, cv::LINE_AA);
    }
    const int col = static_cast<int>(vi % columns), row = static_cast<int>(vi / columns);
    tile.copyTo(grid(cv::Rect(col * options.width_px, row * options.height_px, options.width_px, options.height_px)));
  }
  glBindFramebuffer(GL_FRAMEBUFFER, 0);
  glBindVertexArray(0);
  glUseProgram(0);

  Image image;
  image.width = grid.cols;
  image.height = grid.rows;
  image.rgb.resize(static_cast<std::size_t>(grid.cols) * grid.rows * 3);
  cv::Mat out(grid.rows, grid.cols, CV_8UC3, image.rgb.data());
  cv::cvtColor(grid, out, cv::COLOR_BGR2RGB);
  return image;
}

void write_png(const std::filesystem::path& path, const Image& image) {
  if (image.width <= 0 || image.height <= 0 ||
      image.rgb.size() != static_cast<std::size_t>(image.width) * image.height * 3) {
    throw InvalidInputError(path.string(), "image is empty or its pixel buffer has the wrong size");
  }
  cv::Mat rgb(image.height, image.width, CV_8UC3, const_cast<std::uint8_t*>(image.rgb.data()));
  cv::Mat bgr_image;
  cv::cvtColor(rgb, bgr_image, cv::COLOR_RGB2BGR);
  std::vector<std::uint8_t> png;
  if (!cv::imencode(".png", bgr_image, png)) throw IoError(path.string(), "PNG encoding failed");
  write_file_atomically(path, [&](std::ostream& out) {
    out.write(reinterpret_cast<const char*>(png.data()), static_cast<std::streamsize>(png.size()));
  });
}

void render_scene_png(const std::filesystem::path& path, const Scene& scene, const RenderOptions& options) {
  write_png(path, render_scene(scene, options));
}

}  // namespace gwsim::render
