#pragma once
// The interactive window of `gwsim view`: GLFW + Dear ImGui on OpenGL 4.5 core, drawing with
// gwsim::render's SceneRenderer (the renderer of the PNG renders): a 3-D view of the vessel
// (semi-transparent, centerline) and the wire (tubes coloured by bending energy or contact),
// a virtual fluoroscopy view beside it (C-arm angle adjustable), and a side panel with the
// wire's properties, the controls and the live read-outs.
//
// Input: every key and panel button maps to an Action or a held control, and so does a test:
// key_event() is what the GLFW key callback calls, so a scripted test drives the same path.
//
// Keys: Up/W push, Down/S pull (held, at the push speed), Left/A and Right/D twist (held),
// Space one sub-step, R relax now, Backspace reset, C energy/contact colouring, P screenshot,
// O save the session's script. Mouse (3-D view): left drag orbits, wheel zooms, right drag
// twists the wire, Shift + left click picks the entry (vessel wall or a centerline end).

#include <gwsim/render/gl_context.h>
#include <gwsim/render/render.h>
#include <gwsim/viewer/session.h>

#include <Eigen/Core>

#include <memory>
#include <string>

namespace gwsim::viewer {

/// No window could be opened (no X display, no GLFW, no OpenGL 4.5 core context for it).
/// Derives from render::GlUnavailableError so the CLI reports it as "backend unavailable".
class DisplayUnavailableError : public render::GlUnavailableError {
 public:
  using render::GlUnavailableError::GlUnavailableError;
};

struct WindowOptions {
  int width_px = 1280;
  int height_px = 800;
  int panel_width_px = 340;   ///< the side panel on the left
  std::string title = "gwsim view";
  bool visible = true;        ///< false: hidden window (tests, benchmarks)
  bool vsync = true;          ///< false: frames as fast as they can be drawn (benchmarks)
  int tube_sides = 12;        ///< wire tessellation
  std::string screenshot_path = "gwsim-view.png";
  std::string script_path = "gwsim-view-session.txt";
};

/// What keys and buttons do (one-shot).
enum class Action {
  PushStep,      ///< push 1 mm
  PullStep,      ///< pull 1 mm
  TwistLeft,     ///< twist -15 degrees
  TwistRight,    ///< twist +15 degrees
  StepOne,       ///< one navigation sub-step
  Relax,
  Reset,
  ToggleColouring,
  Screenshot,    ///< write the window to WindowOptions::screenshot_path (PNG)
  SaveScript,    ///< Session::save_script(WindowOptions::script_path)
};

/// Timing of the last frame (ms, wall clock).
struct FrameTiming {
  double frame_ms = 0.0;       ///< whole frame: input, simulation, drawing, swap
  double simulation_ms = 0.0;  ///< session actions run in this frame
  double draw_ms = 0.0;        ///< 3-D view + fluoroscopy + panel, until the swap returns
  ActionTimings action;        ///< the split of the last action (detection / cancellation / relaxation)
};

/// Which part of the window a pixel is in; pixel coordinates: x right, y down, window pixels.
enum class Pane { Panel, Scene3d, Fluoroscopy };

class ViewerWindow {
 public:
  /// Opens the window on `session` (which must outlive it). Throws DisplayUnavailableError when
  /// no display or no OpenGL 4.5 core context can be had.
  ViewerWindow(Session& session, const WindowOptions& options = {});
  ~ViewerWindow();
  ViewerWindow(const ViewerWindow&) = delete;
  ViewerWindow& operator=(const ViewerWindow&) = delete;

  /// One frame: events, held controls for `dt_s` seconds (< 0: the measured time since the
  /// last frame), drawing, swap. Returns false once the window was asked to close.
  bool frame(double dt_s = -1.0);
  /// Frames until the window is closed.
  void run();

  /// The key path: what the GLFW key callback calls (GLFW key codes, pressed or released).
  void key_event(int glfw_key, bool pressed, bool shift = false);
  /// The click path: a left click at window pixel (x, y) with Shift picks the entry.
  bool click(double x_px, double y_px, bool shift);
  /// One-shot actions (keys and panel buttons call this).
  void trigger(Action action);

  /// Reads the next frame's pixels: call before frame(), read captured() after it.
  void request_capture();
  const render::Image& captured() const;
  /// Writes the last captured image (or captures the next frame) as PNG.
  void save_screenshot(const std::string& path);

  /// Window pixel (x right, y down) of a world point in the 3-D view / the fluoroscopy view;
  /// NaN when behind the camera.
  Eigen::Vector2d pixel_in_3d(const Eigen::Vector3d& p_mm) const;
  Eigen::Vector2d pixel_in_fluoroscopy(const Eigen::Vector3d& p_mm) const;
  /// The pane under a window pixel.
  Pane pane_at(double x_px, double y_px) const;

  /// C-arm angles of the fluoroscopy view (rad): LAO > 0 / RAO < 0, cranial > 0 / caudal < 0.
  void set_c_arm(double lao_rad, double cranial_rad);
  WireColouring colouring() const;
  const FrameTiming& last_timing() const;
  int width_px() const;
  int height_px() const;
  /// GL_RENDERER of the window's context.
  std::string renderer() const;
  Session& session();

  struct Impl;  // implementation detail (public so the GLFW callbacks in window.cpp can reach it)

 private:
  std::unique_ptr<Impl> impl_;
};

/// Frame-time measurement with the simulation running: `frames` frames (after `warmup` ones)
/// with push held at the session's push speed and dt = 1/60 s; when the wire is blocked or fully
/// in it pulls back 40 mm, and so on. Returns per-frame times (ms).
struct BenchmarkResult {
  std::vector<double> frame_ms, simulation_ms, draw_ms, detection_ms, cancellation_ms;
  std::string renderer;
  int width_px = 0, height_px = 0;
  double final_depth_mm = 0.0;
};
BenchmarkResult run_benchmark(ViewerWindow& window, int frames, int warmup = 10);
/// JSON: {"renderer", "width_px", "height_px", "frames", "mean_frame_ms", "median_frame_ms",
/// "p95_frame_ms", "fps_mean", "mean_simulation_ms", "mean_draw_ms", "mean_detection_ms",
/// "mean_cancellation_ms", "final_depth_mm", "label"}.
std::string benchmark_json(const BenchmarkResult& result, const std::string& label);

}  // namespace gwsim::viewer
