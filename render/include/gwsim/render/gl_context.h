#pragma once
// A headless OpenGL 4.5 core context through EGL (Mesa llvmpipe or a GPU driver), no X display.
//
// The context renders into framebuffer objects only (it has no window surface). EGL and GL
// headers stay in render/src; this header exposes GL object names as plain unsigned ints.

#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace gwsim::render {

/// No EGL display or no OpenGL 4.5 core context could be opened, or the driver refused what
/// gwsim needs from it (a shader, a framebuffer). what() says which step failed and why.
class GlUnavailableError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// One headless OpenGL 4.5 core context.
///
/// Tries the EGL platforms in order: EGL_PLATFORM_SURFACELESS_MESA, EGL_PLATFORM_DEVICE_EXT
/// (each device from eglQueryDevicesEXT), then eglGetDisplay(EGL_DEFAULT_DISPLAY). Works under
/// `env -i` with Mesa. The context is made current on the constructing thread; a GL context is
/// current on one thread at a time, so call make_current() before GL work on another thread
/// or after another GlContext was made current. Not copyable; movable.
class GlContext {
 public:
  /// Opens the display and creates the context. Throws GlUnavailableError with the EGL error
  /// of every platform tried when none gives a 4.5 core context.
  GlContext();
  ~GlContext();
  GlContext(GlContext&&) noexcept;
  GlContext& operator=(GlContext&&) noexcept;
  GlContext(const GlContext&) = delete;
  GlContext& operator=(const GlContext&) = delete;

  /// Makes this context current on the calling thread (cheap when it already is).
  /// Throws GlUnavailableError when EGL refuses.
  void make_current();
  /// True when this context is current on the calling thread.
  bool is_current() const;

  std::string renderer() const;  ///< GL_RENDERER, e.g. "llvmpipe (LLVM 15.0.6, 256 bits)"
  std::string version() const;   ///< GL_VERSION, e.g. "4.5 (Core Profile) Mesa 22.3.6"
  std::string vendor() const;    ///< GL_VENDOR
  std::string platform() const;  ///< the EGL platform that worked: "surfaceless", "device", "default"

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// True when a GlContext can be created in this process (probed once, then cached).
/// `reason` (if given) receives the GlUnavailableError message when it cannot.
bool gl_available(std::string* reason = nullptr);

/// Shader stages of link_program.
enum class ShaderStage { Vertex, Geometry, Fragment, Compute };

struct ShaderSource {
  ShaderStage stage = ShaderStage::Vertex;
  std::string source;  ///< GLSL, starting with its #version line
};

/// Compiles and links a program in the current context; returns its GL name (delete with
/// delete_program). Throws GlUnavailableError with the info log, naming `label`, on failure.
unsigned int link_program(const std::vector<ShaderSource>& stages, const std::string& label);
void delete_program(unsigned int program);

}  // namespace gwsim::render
