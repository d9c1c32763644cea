// The `gwsim view` window: GLFW + Dear ImGui, drawing through render::SceneRenderer.
#ifndef GL_GLEXT_PROTOTYPES
#define GL_GLEXT_PROTOTYPES 1
#endif
#include <GL/glcorearb.h>
#define GLFW_INCLUDE_NONE
#include <GLFW/glfw3.h>

#include <imgui.h>
#include <backends/imgui_impl_glfw.h>
#include <backends/imgui_impl_opengl3.h>

#include <gwsim/core/error.h>
#include <gwsim/render/scene_renderer.h>
#include <gwsim/viewer/window.h>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cfloat>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <numbers>
#include <numeric>
#include <string>
#include <vector>

namespace gwsim::viewer {

namespace {

using Clock = std::chrono::steady_clock;
constexpr double kPi = std::numbers::pi;
constexpr double kDeg = kPi / 180.0;

double ms_between(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}

// GLFW reports errors through a callback; keep the last one for the exception message.
std::string& last_glfw_error() {
  static std::string e;
  return e;
}
void on_glfw_error(int code, const char* description) {
  last_glfw_error() = "GLFW error " + std::to_string(code) + ": " + (description ? description : "?");
}

// One GLFW init per process (glfwTerminate would close every window of other viewers).
int& glfw_users() {
  static int n = 0;
  return n;
}

struct Rect {
  int x = 0, y = 0, w = 1, h = 1;  // window pixels, y down
};

}  // namespace

struct ViewerWindow::Impl {
  Session& session;
  WindowOptions options;
  GLFWwindow* window = nullptr;
  ImGuiContext* imgui = nullptr;
  std::unique_ptr<render::SceneRenderer> renderer;
  std::string gl_renderer;

  // Camera of the 3-D view (orbit about the vessel's centre), fluoroscopy C-arm.
  double yaw_rad = 0.0, pitch_rad = 0.0, zoom = 1.0;
  double lao_rad = 0.0, cranial_rad = 0.0;
  double fluoro_zoom = 1.0;
  WireColouring colouring = WireColouring::Energy;

  // Held controls (keys set them, the drive slider adds to them).
  bool key_push = false, key_pull = false, key_twist_left = false, key_twist_right = false;
  float drive = 0.0f;  // -1..1 from the panel's slider
  double mouse_twist_rad = 0.0;
  bool dragging_orbit = false, dragging_twist = false;
  double last_x = 0, last_y = 0;

  // Frame bookkeeping.
  Clock::time_point last_frame = Clock::now();
  bool first_frame = true;
  FrameTiming timing;
  int drawn_actions = -1;
  bool drawn_relaxed = false;
  WireColouring drawn_colouring = WireColouring::Energy;
  double drawn_min_radius = -1;
  bool capture_requested = false;
  std::string pending_screenshot;
  render::Image capture;
  std::string status_line;

  // Panel state.
  navigation::WireProperties edit;
  int backend_index = 0;
  char script_path[512] = {};
  char screenshot_path[512] = {};
  char load_path[512] = {};
  int end_choice = 0;
  std::vector<float> plot;

  Impl(Session& s, const WindowOptions& o) : session(s), options(o) {
    std::snprintf(script_path, sizeof script_path, "%s", o.script_path.c_str());
    std::snprintf(screenshot_path, sizeof screenshot_path, "%s", o.screenshot_path.c_str());
    edit = s.wire_properties();
    backend_index = s.navigation_options().backend == navigation::CollisionBackend::Gl ? 1 : 0;
  }

  // ---- layout ----
  Rect panel_rect() const { return {0, 0, std::min(options.panel_width_px, width() - 2), height()}; }
  Rect scene_rect() const {
    const Rect p = panel_rect();
    const int rest = std::max(width() - p.w, 2);
    return {p.w, 0, std::max(rest / 2, 1), height()};
  }
  Rect fluoro_rect() const {
    const Rect s = scene_rect();
    return {s.x + s.w, 0, std::max(width() - s.x - s.w, 1), height()};
  }
  int width() const {
    int w = 1, h = 1;
    glfwGetFramebufferSize(window, &w, &h);
    return std::max(w, 1);
  }
  int height() const {
    int w = 1, h = 1;
    glfwGetFramebufferSize(window, &w, &h);
    return std::max(h, 1);
  }
  render::Viewport gl_viewport(const Rect& r) const { return {r.x, height() - r.y - r.h, r.w, r.h}; }

  render::View scene_view() const {
    render::View v;
    const double cp = std::cos(pitch_rad), sp = std::sin(pitch_rad);
    // yaw 0, pitch 0: the anterior view (looking posterior, +y), superior up.
    v.direction = Eigen::Vector3d(std::sin(yaw_rad) * cp, std::cos(yaw_rad) * cp, -sp);
    v.up = {0, 0, 1};
    v.perspective = false;
    return v;
  }
  render::View fluoro_view() const { return render::c_arm_view(lao_rad, cranial_rad); }

  // ---- the wire as drawn ----
  // Radius: at least 1.5 px in both views, so a thin wire stays visible in a whole-vessel view.
  double min_display_radius_mm() const {
    const Rect s = scene_rect(), f = fluoro_rect();
    const auto c3 = renderer->camera(scene_view(), double(s.w) / s.h, 0.05, zoom);
    const auto cf = renderer->camera(fluoro_view(), double(f.w) / f.h, 0.05, fluoro_zoom);
    const double mm_per_px_3d = 2.0 / (c3.projection(1, 1) * s.h);
    const double mm_per_px_f = 2.0 / (cf.projection(1, 1) * f.h);
    return 1.5 * std::max(mm_per_px_3d, mm_per_px_f);
  }

  void update_wire() {
    const double min_r = min_display_radius_mm();
    if (drawn_actions == session.actions() && drawn_relaxed == session.showing_relaxed() &&
        drawn_colouring == colouring && std::abs(drawn_min_radius - min_r) < 1e-9)
      return;
    const navigation::Guidewire& w = session.display_wire();
    render::SceneWire sw;
    sw.joints_mm = w.joint_positions_mm;
    sw.radius_mm = std::max(w.properties.radius_mm, min_r);
    const int n = w.segment_count();
    if (colouring == WireColouring::Energy) {
      const auto e = session.segment_energies();
      // Fixed scale: the most a joint can store within theta_max.
      const double e_max = 0.5 * w.properties.stiffness * w.properties.theta_max_rad * w.properties.theta_max_rad;
      sw.segment_colours = render::heat_colours(e, 0.0, e_max > 0 ? e_max : 1.0);
    } else {
      const auto c = session.contact_segments();
      sw.segment_colours.assign(static_cast<std::size_t>(n), render::Colour{0.35, 0.35, 0.38});
      for (int i = 0; i < n; ++i)
        if (c[i]) sw.segment_colours[i] = {1.0, 0.55, 0.0};
    }
    // The last action's events: cancelled collisions cyan, those that needed angular
    // propagation yellow, the blocked segment magenta (the wire after a motion only: the
    // relaxed wire has moved away from where they happened).
    if (!session.showing_relaxed()) {
      const auto& st = session.last_stats();
      for (int i : st.cancelled_segments)
        if (i >= 0 && i < n) sw.segment_colours[i] = {0.0, 0.85, 0.95};
      for (int i : st.ap_segments)
        if (i >= 0 && i < n) sw.segment_colours[i] = {1.0, 0.9, 0.0};
    }
    const auto& v = session.last_verdict();
    if (v.blocked && v.segment >= 0 && v.segment < n) sw.segment_colours[v.segment] = {1.0, 0.0, 1.0};
    renderer->set_wires({sw});
    drawn_actions = session.actions();
    drawn_relaxed = session.showing_relaxed();
    drawn_colouring = colouring;
    drawn_min_radius = min_r;
  }

  // ---- actions ----
  void act(Action a) {
    try {
      switch (a) {
        case Action::PushStep: session.push(1.0); break;
        case Action::PullStep: session.pull(1.0); break;
        case Action::TwistLeft: session.twist(-15.0 * kDeg); break;
        case Action::TwistRight: session.twist(15.0 * kDeg); break;
        case Action::StepOne: session.step_one(); break;
        case Action::Relax: {
          const auto& r = session.relax_now();
          status_line = "relaxed: " + relax::to_string(r.status) + ", " + std::to_string(r.iterations) + " iterations";
          break;
        }
        case Action::Reset: session.reset(); edit = session.wire_properties(); break;
        case Action::ToggleColouring:
          colouring = colouring == WireColouring::Energy ? WireColouring::Contact : WireColouring::Energy;
          break;
        case Action::Screenshot:
          pending_screenshot = screenshot_path;
          capture_requested = true;
          break;
        case Action::SaveScript:
          session.save_script(script_path);
          status_line = std::string("script saved to ") + script_path;
          break;
      }
    } catch (const std::exception& e) {
      status_line = std::string("error: ") + e.what();
    }
  }

  void key(int k, bool pressed, bool shift) {
    (void)shift;
    switch (k) {
      case GLFW_KEY_UP: case GLFW_KEY_W: key_push = pressed; return;
      case GLFW_KEY_DOWN: case GLFW_KEY_S: key_pull = pressed; return;
      case GLFW_KEY_LEFT: case GLFW_KEY_A: key_twist_left = pressed; return;
      case GLFW_KEY_RIGHT: case GLFW_KEY_D: key_twist_right = pressed; return;
      default: break;
    }
    if (!pressed) return;
    switch (k) {
      case GLFW_KEY_SPACE: act(Action::StepOne); break;
      case GLFW_KEY_R: act(Action::Relax); break;
      case GLFW_KEY_BACKSPACE: act(Action::Reset); break;
      case GLFW_KEY_C: act(Action::ToggleColouring); break;
      case GLFW_KEY_P: act(Action::Screenshot); break;
      case GLFW_KEY_O: act(Action::SaveScript); break;
      case GLFW_KEY_ESCAPE: glfwSetWindowShouldClose(window, GLFW_TRUE); break;
      default: break;
    }
  }

  bool pick(double x, double y) {
    const Rect s = scene_rect();
    if (x < s.x || x >= s.x + s.w || y < s.y || y >= s.y + s.h) return false;
    const auto cam = renderer->camera(scene_view(), double(s.w) / s.h, 0.05, zoom);
    const double ndc_x = 2.0 * (x - s.x + 0.5) / s.w - 1.0;
    const double ndc_y = 1.0 - 2.0 * (y - s.y + 0.5) / s.h;
    Eigen::Vector3d o, d;
    cam.ray(ndc_x, ndc_y, o, d);
    try {
      const bool ok = session.pick_entry(o, d);
      status_line = ok ? "entry picked" : "no vessel under the click";
      return ok;
    } catch (const std::exception& e) {
      status_line = std::string("error: ") + e.what();
      return false;
    }
  }

  Eigen::Vector2d project(const Eigen::Vector3d& p, const render::View& view, const Rect& r, double z) const {
    const auto cam = renderer->camera(view, double(r.w) / r.h, 0.05, z);
    const Eigen::Vector3d ndc = cam.to_ndc(p);
    if (!ndc.allFinite()) return Eigen::Vector2d::Constant(std::numeric_limits<double>::quiet_NaN());
    return {r.x + (ndc.x() + 1.0) * 0.5 * r.w, r.y + (1.0 - ndc.y()) * 0.5 * r.h};
  }

  // ---- the panel ----
  void panel() {
    const Rect p = panel_rect();
    ImGui::SetNextWindowPos(ImVec2(float(p.x), float(p.y)), ImGuiCond_Always);
    ImGui::SetNextWindowSize(ImVec2(float(p.w), float(p.h)), ImGuiCond_Always);
    ImGui::Begin("gwsim", nullptr, ImGuiWindowFlags_NoMove | ImGuiWindowFlags_NoResize | ImGuiWindowFlags_NoCollapse);
    const auto& wire = session.wire();
    ImGui::TextWrapped("%s", session.vessel().description.c_str());

    if (ImGui::CollapsingHeader("Wire", ImGuiTreeNodeFlags_DefaultOpen)) {
      bool apply = false;
      auto slider = [&](const char* label, double& value, float lo, float hi, const char* fmt, double scale = 1.0) {
        float f = static_cast<float>(value / scale);
        if (ImGui::SliderFloat(label, &f, lo, hi, fmt)) value = f * scale;
        if (ImGui::IsItemDeactivatedAfterEdit()) apply = true;
      };
      slider("segment length", edit.segment_length_mm, 0.5f, 5.0f, "%.2f mm");
      slider("radius", edit.radius_mm, 0.1f, 1.5f, "%.3f mm");
      slider("theta max", edit.theta_max_rad, 1.0f, 90.0f, "%.1f deg", kDeg);
      slider("stiffness", edit.stiffness, 0.0f, 100.0f, "%.2f N mm/rad2");
      ImGui::SliderInt("segments", &edit.segment_count, 10, 400);
      if (ImGui::IsItemDeactivatedAfterEdit()) apply = true;
      int shape = static_cast<int>(edit.tip.shape);
      if (ImGui::Combo("tip shape", &shape, "straight\0angled\0J\0\0")) {
        edit.tip.shape = static_cast<navigation::TipShape>(shape);
        apply = true;
      }
      if (edit.tip.shape == navigation::TipShape::Angled) {
        slider("tip angle", edit.tip.angle_rad, 0.0f, 90.0f, "%.0f deg", kDeg);
        ImGui::SliderInt("tip joints", &edit.tip.segments, 1, 10);
        if (ImGui::IsItemDeactivatedAfterEdit()) apply = true;
      } else if (edit.tip.shape == navigation::TipShape::JShaped) {
        slider("tip curvature", edit.tip.curvature_per_mm, 0.0f, 0.5f, "%.3f 1/mm");
        slider("tip length", edit.tip.length_mm, 0.0f, 30.0f, "%.1f mm");
      }
      if (ImGui::TreeNode("home springs (relaxation)")) {
        slider("k_h", edit.home_springs.home_spring_stiffness, 0.0f, 10.0f, "%.2f N/mm");
        slider("damping", edit.home_springs.damping, 0.0f, 1.0f, "%.2f");
        slider("time step", edit.home_springs.time_step_s, 1e-4f, 1e-2f, "%.4f s");
        ImGui::SliderInt("max iterations", &edit.home_springs.max_iterations, 10, 5000);
        if (ImGui::IsItemDeactivatedAfterEdit()) apply = true;
        slider("tolerance", edit.home_springs.tolerance_mm, 1e-5f, 1e-1f, "%.5f mm");
        ImGui::TreePop();
      }
      if (ImGui::Combo("collision", &backend_index, "cpu\0gl (EGL camera)\0\0")) {
        try {
          session.set_backend(backend_index == 1 ? navigation::CollisionBackend::Gl : navigation::CollisionBackend::Cpu);
        } catch (const std::exception& e) {
          status_line = std::string("backend: ") + e.what();
          backend_index = 0;
        }
        glfwMakeContextCurrent(window);  // the GL backend made its EGL context current
      }
      if (apply) {
        try {
          session.set_wire_properties(edit);
          status_line = "wire rebuilt at " + std::to_string(session.wire().insertion_depth_mm) + " mm";
        } catch (const std::exception& e) {
          status_line = std::string("error: ") + e.what();
          edit = session.wire_properties();
        }
      }
    }

    if (ImGui::CollapsingHeader("Controls", ImGuiTreeNodeFlags_DefaultOpen)) {
      float speed = static_cast<float>(session.push_speed_mm_per_s);
      if (ImGui::SliderFloat("push speed", &speed, 0.5f, 100.0f, "%.1f mm/s")) session.push_speed_mm_per_s = speed;
      ImGui::SliderFloat("drive", &drive, -1.0f, 1.0f, "%.2f (pull .. push)");
      if (ImGui::Button("stop")) drive = 0.0f;
      ImGui::SameLine();
      if (ImGui::Button("push 1 mm")) act(Action::PushStep);
      ImGui::SameLine();
      if (ImGui::Button("pull 1 mm")) act(Action::PullStep);
      if (ImGui::Button("twist -15")) act(Action::TwistLeft);
      ImGui::SameLine();
      if (ImGui::Button("twist +15")) act(Action::TwistRight);
      ImGui::SameLine();
      if (ImGui::Button("step")) act(Action::StepOne);
      if (ImGui::Button("relax now")) act(Action::Relax);
      ImGui::SameLine();
      if (ImGui::Button("reset")) act(Action::Reset);
      ImGui::SameLine();
      if (ImGui::Button(colouring == WireColouring::Energy ? "colour: energy" : "colour: contact"))
        act(Action::ToggleColouring);
      ImGui::TextColored(ImVec4(0.0f, 0.85f, 0.95f, 1.0f), "cancelled");
      ImGui::SameLine();
      ImGui::TextColored(ImVec4(1.0f, 0.9f, 0.0f, 1.0f), "AP");
      ImGui::SameLine();
      ImGui::TextColored(ImVec4(1.0f, 0.0f, 1.0f, 1.0f), "blocked");
      ImGui::SameLine();
      ImGui::TextUnformatted("(last action)");
      if (session.vessel().centerline) {
        const auto ends = session.vessel().centerline->end_nodes();
        if (!ends.empty()) {
          end_choice = std::clamp(end_choice, 0, static_cast<int>(ends.size()) - 1);
          ImGui::SliderInt("end", &end_choice, 0, static_cast<int>(ends.size()) - 1);
          ImGui::SameLine();
          if (ImGui::Button("enter here")) {
            try {
              session.set_entry_at_end(ends[end_choice]);
            } catch (const std::exception& e) {
              status_line = std::string("error: ") + e.what();
            }
          }
        }
      }
      ImGui::TextWrapped("Shift+click the vessel or a centerline end to enter there.");
    }

    if (ImGui::CollapsingHeader("Read-outs", ImGuiTreeNodeFlags_DefaultOpen)) {
      ImGui::Text("inserted %.1f / %.1f mm, twist %.0f deg", wire.insertion_depth_mm,
                  navigation::wire_length_mm(wire.properties), wire.twist_rad / kDeg);
      ImGui::Text("energy %.4f N mm%s", navigation::bending_energy(session.display_wire()),
                  session.showing_relaxed() ? " (relaxed)" : "");
      const auto& hist = session.energy_history();
      plot.resize(hist.size());
      for (std::size_t i = 0; i < hist.size(); ++i) plot[i] = static_cast<float>(hist[i].energy_nmm);
      ImGui::PlotLines("##energy", plot.data(), static_cast<int>(plot.size()), 0, "energy", 0.0f, FLT_MAX,
                       ImVec2(float(p.w) - 20.0f, 60.0f));
      ImGui::TextWrapped("verdict: %s", session.verdict_text().c_str());
      ImGui::Text("collisions %d, cancellations %d, AP %d", session.total_collisions(), session.total_cancellations(),
                  session.total_ap_events());
      const auto& t = timing;
      ImGui::Text("frame %.1f ms (%.0f fps)", t.frame_ms, t.frame_ms > 0 ? 1000.0 / t.frame_ms : 0.0);
      ImGui::Text("sim %.2f ms: detect %.2f, cancel %.2f, relax %.1f", t.simulation_ms, t.action.detection_ms,
                  t.action.cancellation_ms, t.action.relaxation_ms);
      ImGui::Text("draw %.1f ms, %zu commands recorded", t.draw_ms, session.commands().size());
    }

    if (ImGui::CollapsingHeader("Fluoroscopy", ImGuiTreeNodeFlags_DefaultOpen)) {
      float lao = static_cast<float>(lao_rad), cra = static_cast<float>(cranial_rad);
      if (ImGui::SliderAngle("LAO(+)/RAO(-)", &lao, -90.0f, 90.0f)) lao_rad = lao;
      if (ImGui::SliderAngle("CRA(+)/CAU(-)", &cra, -60.0f, 60.0f)) cranial_rad = cra;
      float fz = static_cast<float>(fluoro_zoom);
      if (ImGui::SliderFloat("magnification", &fz, 1.0f, 6.0f, "%.1f")) fluoro_zoom = fz;
    }

    if (ImGui::CollapsingHeader("Record / replay", ImGuiTreeNodeFlags_DefaultOpen)) {
      ImGui::InputText("script", script_path, sizeof script_path);
      if (ImGui::Button("save script")) act(Action::SaveScript);
      ImGui::InputText("play", load_path, sizeof load_path);
      if (ImGui::Button("load + play")) {
        try {
          session.play(navigation::read_commands(load_path));
          status_line = std::string("played ") + load_path;
        } catch (const std::exception& e) {
          status_line = std::string("error: ") + e.what();
        }
      }
      ImGui::InputText("png", screenshot_path, sizeof screenshot_path);
      if (ImGui::Button("screenshot")) act(Action::Screenshot);
    }
    if (!status_line.empty()) ImGui::TextWrapped("%s", status_line.c_str());
    ImGui::End();
  }

  void draw_scene() {
    glBindFramebuffer(GL_FRAMEBUFFER, 0);
    glViewport(0, 0, width(), height());
    glDisable(GL_SCISSOR_TEST);
    glClearColor(0.12f, 0.12f, 0.13f, 1.0f);
    glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
    render::DrawOptions d;
    d.background = {1.0, 1.0, 1.0};
    d.zoom = zoom;
    renderer->draw(scene_view(), gl_viewport(scene_rect()), d);
    render::FluoroscopyOptions f;
    f.zoom = fluoro_zoom;
    f.downsample = 3;  // sums at a third of the resolution: 60 fps on llvmpipe at 1024 x 768 (an X-ray image is soft)
    renderer->draw_fluoroscopy(fluoro_view(), gl_viewport(fluoro_rect()), f);
  }

  void read_back() {
    const int w = width(), h = height();
    std::vector<std::uint8_t> rgba(static_cast<std::size_t>(w) * h * 4);
    glReadBuffer(GL_BACK);
    glPixelStorei(GL_PACK_ALIGNMENT, 1);
    glReadPixels(0, 0, w, h, GL_RGBA, GL_UNSIGNED_BYTE, rgba.data());
    capture.width = w;
    capture.height = h;
    capture.rgb.resize(static_cast<std::size_t>(w) * h * 3);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x)
        for (int c = 0; c < 3; ++c)
          capture.rgb[(static_cast<std::size_t>(y) * w + x) * 3 + c] =
              rgba[(static_cast<std::size_t>(h - 1 - y) * w + x) * 4 + c];
  }

  bool frame(double dt) {
    const auto t0 = Clock::now();
    glfwPollEvents();
    if (glfwWindowShouldClose(window)) return false;
    if (dt < 0) dt = first_frame ? 0.0 : std::chrono::duration<double>(t0 - last_frame).count();
    first_frame = false;
    last_frame = t0;
    glfwMakeContextCurrent(window);

    // Simulation: held keys, the drive slider and mouse twist.
    const auto ts = Clock::now();
    const int actions_before = session.actions();
    const double push_dir = (key_push ? 1.0 : 0.0) - (key_pull ? 1.0 : 0.0) + drive;
    const int twist_dir = (key_twist_right ? 1 : 0) - (key_twist_left ? 1 : 0);
    try {
      if (push_dir != 0.0 && dt > 0) {
        const double length = std::abs(push_dir) * session.push_speed_mm_per_s * std::min(dt, 0.1);
        if (push_dir > 0) session.push(length);
        else session.pull(length);
      }
      if (twist_dir != 0) session.advance(dt, 0, twist_dir);
      if (mouse_twist_rad != 0.0) {
        session.twist(mouse_twist_rad);
        mouse_twist_rad = 0.0;
      }
    } catch (const std::exception& e) {
      status_line = std::string("error: ") + e.what();
    }
    timing.simulation_ms = ms_between(ts, Clock::now());
    if (session.actions() != actions_before) timing.action = session.last_timings();

    const auto td = Clock::now();
    ImGui_ImplOpenGL3_NewFrame();
    ImGui_ImplGlfw_NewFrame();
    ImGui::NewFrame();
    panel();  // buttons act here, before the scene is drawn
    if (session.actions() != actions_before) timing.action = session.last_timings();
    ImGui::Render();
    glfwMakeContextCurrent(window);
    update_wire();
    draw_scene();
    ImGui_ImplOpenGL3_RenderDrawData(ImGui::GetDrawData());
    if (capture_requested) {
      read_back();
      capture_requested = false;
      if (!pending_screenshot.empty()) {
        try {
          render::write_png(pending_screenshot, capture);
          status_line = "screenshot " + pending_screenshot;
        } catch (const std::exception& e) {
          status_line = std::string("error: ") + e.what();
        }
        pending_screenshot.clear();
      }
    }
    glfwSwapBuffers(window);
    const auto t1 = Clock::now();
    timing.draw_ms = ms_between(td, t1);
    timing.frame_ms = ms_between(t0, t1);
    return true;
  }
};

namespace {

ViewerWindow::Impl* impl_of(GLFWwindow* w) { return static_cast<ViewerWindow::Impl*>(glfwGetWindowUserPointer(w)); }

void on_key(GLFWwindow* w, int key, int, int action, int mods) {
  if (ImGui::GetCurrentContext() && ImGui::GetIO().WantCaptureKeyboard) return;
  if (action == GLFW_REPEAT) return;
  if (auto* m = impl_of(w)) m->key(key, action == GLFW_PRESS, (mods & GLFW_MOD_SHIFT) != 0);
}

void on_mouse_button(GLFWwindow* w, int button, int action, int mods) {
  auto* m = impl_of(w);
  if (!m) return;
  if (action == GLFW_RELEASE) {
    m->dragging_orbit = m->dragging_twist = false;
    return;
  }
  if (ImGui::GetCurrentContext() && ImGui::GetIO().WantCaptureMouse) return;
  double x = 0, y = 0;
  glfwGetCursorPos(w, &x, &y);
  const Rect s = m->scene_rect();
  if (x < s.x || x >= s.x + s.w) return;
  if (button == GLFW_MOUSE_BUTTON_LEFT && (mods & GLFW_MOD_SHIFT)) {
    m->pick(x, y);
    return;
  }
  m->last_x = x;
  m->last_y = y;
  if (button == GLFW_MOUSE_BUTTON_LEFT) m->dragging_orbit = true;
  if (button == GLFW_MOUSE_BUTTON_RIGHT) m->dragging_twist = true;
}

void on_cursor(GLFWwindow* w, double x, double y) {
  auto* m = impl_of(w);
  if (!m) return;
  const double dx = x - m->last_x, dy = y - m->last_y;
  m->last_x = x;
  m->last_y = y;
  if (m->dragging_orbit) {
    m->yaw_rad += dx * 0.01;
    m->pitch_rad = std::clamp(m->pitch_rad + dy * 0.01, -1.45, 1.45);
  }
  if (m->dragging_twist) m->mouse_twist_rad += dx * 0.01;
}

void on_scroll(GLFWwindow* w, double, double dy) {
  auto* m = impl_of(w);
  if (!m || (ImGui::GetCurrentContext() && ImGui::GetIO().WantCaptureMouse)) return;
  m->zoom = std::clamp(m->zoom * std::pow(1.15, dy), 0.2, 40.0);
}

}  // namespace

ViewerWindow::ViewerWindow(Session& session, const WindowOptions& options)
    : impl_(std::make_unique<Impl>(session, options)) {
  if (options.width_px < 200 || options.height_px < 150 || options.width_px > 16384 || options.height_px > 16384)
    throw InvalidInputError("window size", "must be 200x150 .. 16384x16384 px");
  glfwSetErrorCallback(on_glfw_error);
  if (glfw_users() == 0) {
    last_glfw_error().clear();
    if (!glfwInit()) {
      throw DisplayUnavailableError("no display: GLFW could not be initialised (" +
                                    (last_glfw_error().empty() ? std::string("unknown reason") : last_glfw_error()) +
                                    "); is DISPLAY set to a running X server?");
    }
  }
  ++glfw_users();
  glfwWindowHint(GLFW_CONTEXT_VERSION_MAJOR, 4);
  glfwWindowHint(GLFW_CONTEXT_VERSION_MINOR, 5);
  glfwWindowHint(GLFW_OPENGL_PROFILE, GLFW_OPENGL_CORE_PROFILE);
  glfwWindowHint(GLFW_OPENGL_FORWARD_COMPAT, GLFW_TRUE);
  glfwWindowHint(GLFW_VISIBLE, options.visible ? GLFW_TRUE : GLFW_FALSE);
  glfwWindowHint(GLFW_DEPTH_BITS, 24);
  glfwWindowHint(GLFW_RESIZABLE, GLFW_TRUE);
  Impl& m = *impl_;
  m.window = glfwCreateWindow(options.width_px, options.height_px, options.title.c_str(), nullptr, nullptr);
  if (!m.window) {
    if (--glfw_users() == 0) glfwTerminate();
    throw DisplayUnavailableError("no OpenGL 4.5 core window could be opened (" + last_glfw_error() + ")");
  }
  glfwMakeContextCurrent(m.window);
  glfwSwapInterval(options.vsync ? 1 : 0);
  if (const auto* r = glGetString(GL_RENDERER)) m.gl_renderer = reinterpret_cast<const char*>(r);
  glfwSetWindowUserPointer(m.window, &m);
  // Ours first: ImGui's backend chains to the callbacks installed before it.
  glfwSetKeyCallback(m.window, on_key);
  glfwSetMouseButtonCallback(m.window, on_mouse_button);
  glfwSetCursorPosCallback(m.window, on_cursor);
  glfwSetScrollCallback(m.window, on_scroll);
  try {
    m.renderer = std::make_unique<render::SceneRenderer>();
    render::Scene scene;
    const VesselCase& v = session.vessel();
    scene.meshes.push_back({v.wall, {0.85, 0.25, 0.25}, 0.3});
    if (v.centerline) scene.centerlines.push_back({*v.centerline, {0.2, 0.4, 0.9}, 1.5});
    m.renderer->set_scene(scene, options.tube_sides);
  } catch (...) {
    m.renderer.reset();
    glfwDestroyWindow(m.window);
    if (--glfw_users() == 0) glfwTerminate();
    throw;
  }
  IMGUI_CHECKVERSION();
  m.imgui = ImGui::CreateContext();
  ImGui::GetIO().IniFilename = nullptr;  // no imgui.ini in the working directory
  ImGui::StyleColorsDark();
  ImGui_ImplGlfw_InitForOpenGL(m.window, true);
  ImGui_ImplOpenGL3_Init("#version 450");
}

ViewerWindow::~ViewerWindow() {
  Impl& m = *impl_;
  glfwMakeContextCurrent(m.window);
  ImGui_ImplOpenGL3_Shutdown();
  ImGui_ImplGlfw_Shutdown();
  ImGui::DestroyContext(m.imgui);
  m.renderer.reset();
  glfwDestroyWindow(m.window);
  if (--glfw_users() == 0) glfwTerminate();
}

bool ViewerWindow::frame(double dt_s) { return impl_->frame(dt_s); }
void ViewerWindow::run() {
  while (impl_->frame(-1.0)) {
  }
}
void ViewerWindow::key_event(int glfw_key, bool pressed, bool shift) { impl_->key(glfw_key, pressed, shift); }
bool ViewerWindow::click(double x_px, double y_px, bool shift) { return shift && impl_->pick(x_px, y_px); }
void ViewerWindow::trigger(Action action) { impl_->act(action); }
void ViewerWindow::request_capture() { impl_->capture_requested = true; }
const render::Image& ViewerWindow::captured() const { return impl_->capture; }
void ViewerWindow::save_screenshot(const std::string& path) {
  if (impl_->capture.rgb.empty()) {
    request_capture();
    frame(0.0);
  }
  render::write_png(path, impl_->capture);
}
Eigen::Vector2d ViewerWindow::pixel_in_3d(const Eigen::Vector3d& p) const {
  return impl_->project(p, impl_->scene_view(), impl_->scene_rect(), impl_->zoom);
}
Eigen::Vector2d ViewerWindow::pixel_in_fluoroscopy(const Eigen::Vector3d& p) const {
  return impl_->project(p, impl_->fluoro_view(), impl_->fluoro_rect(), impl_->fluoro_zoom);
}
Pane ViewerWindow::pane_at(double x, double) const {
  if (x < impl_->panel_rect().w) return Pane::Panel;
  const Rect s = impl_->scene_rect();
  return x < s.x + s.w ? Pane::Scene3d : Pane::Fluoroscopy;
}
void ViewerWindow::set_c_arm(double lao_rad, double cranial_rad) {
  impl_->lao_rad = lao_rad;
  impl_->cranial_rad = cranial_rad;
}
WireColouring ViewerWindow::colouring() const { return impl_->colouring; }
const FrameTiming& ViewerWindow::last_timing() const { return impl_->timing; }
int ViewerWindow::width_px() const { return impl_->width(); }
int ViewerWindow::height_px() const { return impl_->height(); }
std::string ViewerWindow::renderer() const { return impl_->gl_renderer; }
Session& ViewerWindow::session() { return impl_->session; }

BenchmarkResult run_benchmark(ViewerWindow& window, int frames, int warmup) {
  if (frames < 1) throw InvalidInputError("frames", "must be >= 1");
  BenchmarkResult r;
  Session& s = window.session();
  bool pulling = false;
  double pull_until = 0.0;
  for (int f = 0; f < warmup + frames; ++f) {
    // Ping-pong: push until blocked or fully in, then pull back 40 mm, so every frame simulates.
    const auto& st = s.last_stats();
    const double depth = s.wire().insertion_depth_mm;
    if (!pulling && (st.blocked() || st.limit_reached) && s.commands().size() > 0 &&
        s.commands().back().kind == navigation::WireCommand::Kind::Push) {
      pulling = true;
      pull_until = std::max(0.0, depth - 40.0);
    }
    if (pulling && depth <= pull_until + 1e-9) pulling = false;
    window.key_event(pulling ? GLFW_KEY_DOWN : GLFW_KEY_UP, true);
    window.key_event(pulling ? GLFW_KEY_UP : GLFW_KEY_DOWN, false);
    window.frame(1.0 / 60.0);
    if (f < warmup) continue;
    const FrameTiming& t = window.last_timing();
    r.frame_ms.push_back(t.frame_ms);
    r.simulation_ms.push_back(t.simulation_ms);
    r.draw_ms.push_back(t.draw_ms);
    r.detection_ms.push_back(s.last_timings().detection_ms);
    r.cancellation_ms.push_back(s.last_timings().cancellation_ms);
  }
  window.key_event(GLFW_KEY_UP, false);
  window.key_event(GLFW_KEY_DOWN, false);
  r.renderer = window.renderer();
  r.width_px = window.width_px();
  r.height_px = window.height_px();
  r.final_depth_mm = s.wire().insertion_depth_mm;
  return r;
}

std::string benchmark_json(const BenchmarkResult& r, const std::string& label) {
  auto mean = [](const std::vector<double>& v) {
    return v.empty() ? 0.0 : std::accumulate(v.begin(), v.end(), 0.0) / static_cast<double>(v.size());
  };
  auto quantile = [](std::vector<double> v, double q) {
    if (v.empty()) return 0.0;
    std::sort(v.begin(), v.end());
    return v[std::min(v.size() - 1, static_cast<std::size_t>(q * static_cast<double>(v.size())))];
  };
  nlohmann::ordered_json j;
  j["label"] = label;
  j["renderer"] = r.renderer;
  j["width_px"] = r.width_px;
  j["height_px"] = r.height_px;
  j["frames"] = r.frame_ms.size();
  j["mean_frame_ms"] = mean(r.frame_ms);
  j["median_frame_ms"] = quantile(r.frame_ms, 0.5);
  j["p95_frame_ms"] = quantile(r.frame_ms, 0.95);
  j["fps_mean"] = mean(r.frame_ms) > 0 ? 1000.0 / mean(r.frame_ms) : 0.0;
  j["mean_simulation_ms"] = mean(r.simulation_ms);
  j["mean_draw_ms"] = mean(r.draw_ms);
  j["mean_detection_ms"] = mean(r.detection_ms);
  j["mean_cancellation_ms"] = mean(r.cancellation_ms);
  j["final_depth_mm"] = r.final_depth_mm;
  return j.dump(2);
}

}  // namespace gwsim::viewer
