#include "gl_headers.h"

#include <gwsim/render/gl_context.h>

#include <map>
#include <mutex>
#include <sstream>

namespace gwsim::render {
namespace {

// Displays are shared by every GlContext of the process: eglTerminate would destroy the other
// contexts' resources, so a display is terminated only when its last context goes away.
std::mutex& display_mutex() {
  static std::mutex m;
  return m;
}
std::map<EGLDisplay, int>& display_refs() {
  static std::map<EGLDisplay, int> refs;
  return refs;
}

std::string egl_error_name(EGLint e) {
  switch (e) {
    case EGL_SUCCESS: return "EGL_SUCCESS";
    case EGL_NOT_INITIALIZED: return "EGL_NOT_INITIALIZED";
    case EGL_BAD_ACCESS: return "EGL_BAD_ACCESS";
    case EGL_BAD_ALLOC: return "EGL_BAD_ALLOC";
    case EGL_BAD_ATTRIBUTE: return "EGL_BAD_ATTRIBUTE";
    case EGL_BAD_CONFIG: return "EGL_BAD_CONFIG";
    case EGL_BAD_CONTEXT: return "EGL_BAD_CONTEXT";
    case EGL_BAD_DISPLAY: return "EGL_BAD_DISPLAY";
    case EGL_BAD_MATCH: return "EGL_BAD_MATCH";
    case EGL_BAD_PARAMETER: return "EGL_BAD_PARAMETER";
    default: {
      std::ostringstream s;
      s << "EGL error 0x" << std::hex << e;
      return s.str();
    }
  }
}

bool has_extension(const char* list, const std::string& name) {
  if (list == nullptr) return false;
  const std::string all = std::string(" ") + list + " ";
  return all.find(" " + name + " ") != std::string::npos;
}

struct Attempt {
  EGLDisplay display = EGL_NO_DISPLAY;
  EGLContext context = EGL_NO_CONTEXT;
};

// Initialises `display` and creates a 4.5 core context on it; on failure appends why to `log`.
Attempt try_display(EGLDisplay display, const std::string& what, std::ostringstream& log) {
  Attempt a;
  if (display == EGL_NO_DISPLAY) {
    log << "  " << what << ": no display (" << egl_error_name(eglGetError()) << ")\n";
    return a;
  }
  {
    std::lock_guard<std::mutex> lock(display_mutex());
    EGLint major = 0, minor = 0;
    if (display_refs()[display] == 0 && !eglInitialize(display, &major, &minor)) {
      log << "  " << what << ": eglInitialize failed (" << egl_error_name(eglGetError()) << ")\n";
      display_refs().erase(display);
      return a;
    }
    ++display_refs()[display];
  }
  auto release = [&] {
    std::lock_guard<std::mutex> lock(display_mutex());
    if (--display_refs()[display] == 0) {
      display_refs().erase(display);
      eglTerminate(display);
    }
  };
  if (!eglBindAPI(EGL_OPENGL_API)) {
    log << "  " << what << ": eglBindAPI(EGL_OPENGL_API) failed (" << egl_error_name(eglGetError()) << ")\n";
    release();
    return a;
  }
  const char* extensions = eglQueryString(display, EGL_EXTENSIONS);
  EGLConfig config = EGL_NO_CONFIG_KHR;
  const EGLint config_attribs[] = {EGL_RENDERABLE_TYPE, EGL_OPENGL_BIT, EGL_NONE};
  EGLint n_configs = 0;
  EGLConfig chosen{};
  if (eglChooseConfig(display, config_attribs, &chosen, 1, &n_configs) && n_configs > 0) {
    config = chosen;
  } else if (!has_extension(extensions, "EGL_KHR_no_config_context") &&
             !has_extension(extensions, "EGL_MESA_configless_context")) {
    log << "  " << what << ": no EGL_OPENGL_BIT config and no configless contexts\n";
    release();
    return a;
  }
  if (!has_extension(extensions, "EGL_KHR_surfaceless_context")) {
    log << "  " << what << ": EGL_KHR_surfaceless_context missing\n";
    release();
    return a;
  }
  const EGLint context_attribs[] = {EGL_CONTEXT_MAJOR_VERSION, 4, EGL_CONTEXT_MINOR_VERSION, 5,
                                    EGL_CONTEXT_OPENGL_PROFILE_MASK, EGL_CONTEXT_OPENGL_CORE_PROFILE_BIT,
                                    EGL_NONE};
  EGLContext context = eglCreateContext(display, config, EGL_NO_CONTEXT, context_attribs);
  if (context == EGL_NO_CONTEXT) {
    log << "  " << what << ": no OpenGL 4.5 core context (" << egl_error_name(eglGetError()) << ")\n";
    release();
    return a;
  }
  if (!eglMakeCurrent(display, EGL_NO_SURFACE, EGL_NO_SURFACE, context)) {
    log << "  " << what << ": eglMakeCurrent failed (" << egl_error_name(eglGetError()) << ")\n";
    eglDestroyContext(display, context);
    release();
    return a;
  }
  GLint gl_major = 0, gl_minor = 0;
  glGetIntegerv(GL_MAJOR_VERSION, &gl_major);
  glGetIntegerv(GL_MINOR_VERSION, &gl_minor);
  if (gl_major * 10 + gl_minor < 45) {
    log << "  " << what << ": context is OpenGL " << gl_major << "." << gl_minor << ", need 4.5\n";
    eglMakeCurrent(display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
    eglDestroyContext(display, context);
    release();
    return a;
  }
  a.display = display;
  a.context = context;
  return a;
}

std::string gl_string(GLenum name) {
  const auto* s = reinterpret_cast<const char*>(glGetString(name));
  return s ? s : "";
}

}  // namespace

struct GlContext::Impl {
  EGLDisplay display = EGL_NO_DISPLAY;
  EGLContext context = EGL_NO_CONTEXT;
  std::string platform;
  std::string renderer, version, vendor;
};

GlContext::GlContext() : impl_(std::make_unique<Impl>()) {
  std::ostringstream log;
  const char* client_extensions = eglQueryString(EGL_NO_DISPLAY, EGL_EXTENSIONS);
  auto get_platform_display =
      reinterpret_cast<PFNEGLGETPLATFORMDISPLAYEXTPROC>(eglGetProcAddress("eglGetPlatformDisplayEXT"));
  Attempt found;
  if (get_platform_display && has_extension(client_extensions, "EGL_MESA_platform_surfaceless")) {
    found = try_display(get_platform_display(EGL_PLATFORM_SURFACELESS_MESA, EGL_DEFAULT_DISPLAY, nullptr),
                        "surfaceless platform", log);
    if (found.context != EGL_NO_CONTEXT) impl_->platform = "surfaceless";
  } else {
    log << "  surfaceless platform: EGL_MESA_platform_surfaceless not offered\n";
  }
  if (found.context == EGL_NO_CONTEXT) {
    auto query_devices = reinterpret_cast<PFNEGLQUERYDEVICESEXTPROC>(eglGetProcAddress("eglQueryDevicesEXT"));
    if (get_platform_display && query_devices && has_extension(client_extensions, "EGL_EXT_platform_device")) {
      EGLDeviceEXT devices[16];
      EGLint n_devices = 0;
      if (query_devices(16, devices, &n_devices)) {
        for (EGLint i = 0; i < n_devices && found.context == EGL_NO_CONTEXT; ++i) {
          found = try_display(get_platform_display(EGL_PLATFORM_DEVICE_EXT, devices[i], nullptr),
                              "device platform, device " + std::to_string(i), log);
          if (found.context != EGL_NO_CONTEXT) impl_->platform = "device";
        }
      }
      if (n_devices == 0) log << "  device platform: no EGL devices\n";
    } else {
      log << "  device platform: EGL_EXT_platform_device not offered\n";
    }
  }
  if (found.context == EGL_NO_CONTEXT) {
    found = try_display(eglGetDisplay(EGL_DEFAULT_DISPLAY), "eglGetDisplay(EGL_DEFAULT_DISPLAY)", log);
    if (found.context != EGL_NO_CONTEXT) impl_->platform = "default";
  }
  if (found.context == EGL_NO_CONTEXT) {
    throw GlUnavailableError("no headless OpenGL 4.5 core context could be opened through EGL:\n" + log.str());
  }
  impl_->display = found.display;
  impl_->context = found.context;
  impl_->renderer = gl_string(GL_RENDERER);
  impl_->version = gl_string(GL_VERSION);
  impl_->vendor = gl_string(GL_VENDOR);
}

GlContext::~GlContext() {
  if (!impl_ || impl_->context == EGL_NO_CONTEXT) return;
  if (eglGetCurrentContext() == impl_->context) {
    eglMakeCurrent(impl_->display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
  }
  eglDestroyContext(impl_->display, impl_->context);
  std::lock_guard<std::mutex> lock(display_mutex());
  if (--display_refs()[impl_->display] == 0) {
    display_refs().erase(impl_->display);
    eglTerminate(impl_->display);
  }
}

GlContext::GlContext(GlContext&&) noexcept = default;
GlContext& GlContext::operator=(GlContext&& other) noexcept {
  if (this != &other) {
    GlContext dying(std::move(*this));
    impl_ = std::move(other.impl_);
  }
  return *this;
}

void GlContext::make_current() {
  if (!impl_) throw GlUnavailableError("GlContext: used after move");
  if (eglGetCurrentContext() == impl_->context) return;
  if (!eglMakeCurrent(impl_->display, EGL_NO_SURFACE, EGL_NO_SURFACE, impl_->context)) {
    throw GlUnavailableError("GlContext: eglMakeCurrent failed (" + egl_error_name(eglGetError()) + ")");
  }
}

bool GlContext::is_current() const { return impl_ && eglGetCurrentContext() == impl_->context; }
std::string GlContext::renderer() const { return impl_ ? impl_->renderer : ""; }
std::string GlContext::version() const { return impl_ ? impl_->version : ""; }
std::string GlContext::vendor() const { return impl_ ? impl_->vendor : ""; }
std::string GlContext::platform() const { return impl_ ? impl_->platform : ""; }

bool gl_available(std::string* reason) {
  static std::once_flag once;
  static bool available = false;
  static std::string why;
  std::call_once(once, [] {
    try {
      // Restore whatever context the caller had current; the probe context dies here.
      EGLDisplay previous_display = eglGetCurrentDisplay();
      EGLContext previous_context = eglGetCurrentContext();
      {
        GlContext probe;
      }
      if (previous_context != EGL_NO_CONTEXT) {
        eglMakeCurrent(previous_display, EGL_NO_SURFACE, EGL_NO_SURFACE, previous_context);
      }
      available = true;
    } catch (const GlUnavailableError& e) {
      why = e.what();
    }
  });
  if (reason) *reason = why;
  return available;
}

unsigned int link_program(const std::vector<ShaderSource>& stages, const std::string& label) {
  const GLuint program = glCreateProgram();
  std::vector<GLuint> shaders;
  auto cleanup = [&] {
    for (GLuint s : shaders) glDeleteShader(s);
  };
  for (const auto& stage : stages) {
    GLenum type = GL_VERTEX_SHADER;
    const char* stage_name = "vertex";
    switch (stage.stage) {
      case ShaderStage::Vertex: type = GL_VERTEX_SHADER; stage_name = "vertex"; break;
      case ShaderStage::Geometry: type = GL_GEOMETRY_SHADER; stage_name = "geometry"; break;
      case ShaderStage::Fragment: type = GL_FRAGMENT_SHADER; stage_name = "fragment"; break;
      case ShaderStage::Compute: type = GL_COMPUTE_SHADER; stage_name = "compute"; break;
    }
    const GLuint shader = glCreateShader(type);
    shaders.push_back(shader);
    const char* src = stage.source.c_str();
    glShaderSource(shader, 1, &src, nullptr);
    glCompileShader(shader);
    GLint ok = 0;
    glGetShaderiv(shader, GL_COMPILE_STATUS, &ok);
    if (!ok) {
      GLint length = 0;
      glGetShaderiv(shader, GL_INFO_LOG_LENGTH, &length);
      std::string info(static_cast<std::size_t>(std::max(length, 1)), '\0');
      glGetShaderInfoLog(shader, length, nullptr, info.data());
      cleanup();
      glDeleteProgram(program);
      throw GlUnavailableError(label + ": " + stage_name + " shader does not compile: " + info);
    }
    glAttachShader(program, shader);
  }
  glLinkProgram(program);
  cleanup();
  GLint ok = 0;
  glGetProgramiv(program, GL_LINK_STATUS, &ok);
  if (!ok) {
    GLint length = 0;
    glGetProgramiv(program, GL_INFO_LOG_LENGTH, &length);
    std::string info(static_cast<std::size_t>(std::max(length, 1)), '\0');
    glGetProgramInfoLog(program, length, nullptr, info.data());
    glDeleteProgram(program);
    throw GlUnavailableError(label + ": program does not link: " + info);
  }
  return program;
}

void delete_program(unsigned int program) {
  if (program != 0) glDeleteProgram(program);
}

}  // namespace gwsim::render
