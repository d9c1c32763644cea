#include "gl_headers.h"

#include <gwsim/core/error.h>
#include <gwsim/core/file_util.h>
#include <gwsim/render/gl_context.h>
#include <gwsim/render/render.h>
#include <gwsim/render/scene_renderer.h>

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

bool finite(const Eigen::Vector3d& p) { return p.allFinite(); }

void check_colour(const Colour& c, const std::string& field) {
  if (!std::isfinite(c.r) || !std::isfinite(c.g) || !std::isfinite(c.b)) {
    throw InvalidInputError(field, "colour is not finite");
  }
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
  validate_scene(scene);

  const int ss = options.supersample;
  const int w = options.width_px * ss, h = options.height_px * ss;
  const int columns = options.columns > 0 ? options.columns
                                          : static_cast<int>(std::ceil(std::sqrt(double(options.views.size()))));
  const int rows = static_cast<int>((options.views.size() + columns - 1) / columns);

  CurrentContextGuard restore;
  GlContext context;
  SceneRenderer renderer;
  renderer.set_scene(scene, options.tube_sides);
  Framebuffer framebuffer(w, h);

  cv::Mat grid(rows * options.height_px, columns * options.width_px, CV_8UC3, bgr(options.background));
  std::vector<std::uint8_t> pixels(static_cast<std::size_t>(w) * h * 4);
  DrawOptions draw;
  draw.background = options.background;
  draw.margin_fraction = options.margin_fraction;
  draw.pixel_scale = ss;

  glBindFramebuffer(GL_FRAMEBUFFER, framebuffer.fbo);
  for (std::size_t vi = 0; vi < options.views.size(); ++vi) {
    const View& view = options.views[vi];
    renderer.draw(view, Viewport{0, 0, w, h}, draw);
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
