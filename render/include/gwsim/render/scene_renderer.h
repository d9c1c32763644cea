#pragma once
// The GL drawing behind render_scene, usable in any current OpenGL 4.5 core context: the EGL
// offscreen framebuffer of render_scene, or a window's default framebuffer (gwsim view).
//
// SceneRenderer owns the shaders and the GPU buffers of one Scene. It draws into the framebuffer
// bound to GL_DRAW_FRAMEBUFFER when draw() is called, into the given viewport rectangle; it
// opens no context itself and needs no EGL. All its methods need the context it was created in
// to be current.

#include <gwsim/render/render.h>

#include <Eigen/Core>

#include <memory>
#include <vector>

namespace gwsim::render {

/// A rectangle of the bound framebuffer, GL convention: (x, y) is the lower-left corner (px).
struct Viewport {
  int x = 0, y = 0;
  int width = 1, height = 1;
};

/// How one view is drawn.
struct DrawOptions {
  Colour background{1.0, 1.0, 1.0};
  bool clear = true;              ///< clear the viewport (colour and depth) first
  double margin_fraction = 0.05;  ///< empty border around the fitted bounding box, per side, [0, 0.5)
  double zoom = 1.0;              ///< > 1 magnifies about the fit centre (orthographic and perspective)
  double pixel_scale = 1.0;       ///< line widths are multiplied by this (supersampling)
};

/// The camera of one draw: positions given to GL are relative to `centre` (keeps floats precise).
/// clip = projection * view * (p_world - centre).
struct CameraMatrices {
  Eigen::Matrix4d view = Eigen::Matrix4d::Identity();
  Eigen::Matrix4d projection = Eigen::Matrix4d::Identity();
  Eigen::Vector3d centre{0, 0, 0};
  bool perspective = false;
  /// Normalised device coordinates (x, y, z in -1..1 when visible) of a world point.
  Eigen::Vector3d to_ndc(const Eigen::Vector3d& p_world) const;
  /// The world ray under an NDC point (x, y in -1..1): origin on the near plane, unit direction.
  void ray(double ndc_x, double ndc_y, Eigen::Vector3d& origin, Eigen::Vector3d& direction) const;
};

/// X-ray-like projection settings (draw_fluoroscopy). The image is I = exp(-mu_vessel * t_v -
/// mu_wire * n_w): t_v the contrast-filled lumen thickness along the ray (mm, from the closed
/// wall surfaces), n_w the number of wire surface layers on the ray (the wire is radio-opaque).
struct FluoroscopyOptions {
  double vessel_attenuation_per_mm = 0.04;  ///< mu_vessel (1/mm)
  double wire_attenuation = 3.0;            ///< mu_wire per wire surface layer
  Colour bright{0.92, 0.92, 0.90};          ///< unattenuated intensity (the detector's "white")
  double margin_fraction = 0.05;
  double zoom = 1.0;
  /// The attenuation sums are accumulated at 1/downsample of the viewport's resolution (1..4) and
  /// read back nearest: an X-ray image is soft anyway, and fill rate is what limits a software
  /// rasteriser (llvmpipe) in an interactive window.
  int downsample = 1;
};

/// Throws InvalidInputError for what render_scene refuses in a scene (non-finite points or
/// colours, face or branch indices out of range, radius or line width <= 0, segment_colours of the
/// wrong length). Needs no GL.
void validate_scene(const Scene& scene);

class SceneRenderer {
 public:
  /// Compiles the shaders in the current context. Throws GlUnavailableError (shader or GL error).
  SceneRenderer();
  ~SceneRenderer();
  SceneRenderer(const SceneRenderer&) = delete;
  SceneRenderer& operator=(const SceneRenderer&) = delete;

  /// Validates and uploads `scene` (meshes, centerlines, wires); the camera fit is the bounding
  /// box of this scene and stays fixed until the next set_scene. Throws InvalidInputError for a
  /// bad scene (as render_scene), `tube_sides` outside 3..256.
  void set_scene(const Scene& scene, int tube_sides = 16);
  /// Replaces only the wires (cheap: re-tessellates the tubes); the camera fit is kept.
  /// Throws InvalidInputError for bad wires.
  void set_wires(const std::vector<SceneWire>& wires);
  /// The wires as last given (set_scene or set_wires).
  const std::vector<SceneWire>& wires() const;

  /// The camera a draw of `view` into a viewport of `aspect` = width / height uses.
  CameraMatrices camera(const View& view, double aspect, double margin_fraction = 0.05, double zoom = 1.0) const;

  /// Draws the scene from `view` into `viewport` of the bound draw framebuffer: opaque wires and
  /// centerlines, then the meshes back to front, blended. Leaves depth test and blending off.
  /// Throws InvalidInputError for a bad view (zero direction, up parallel to it).
  void draw(const View& view, const Viewport& viewport, const DrawOptions& options = {});

  /// Draws a virtual fluoroscopy image of the scene from `view` (orthographic: a C-arm far away)
  /// into `viewport` of the bound draw framebuffer (see FluoroscopyOptions). Centerlines are not
  /// drawn; meshes count by their lumen thickness, wires are opaque.
  void draw_fluoroscopy(const View& view, const Viewport& viewport, const FluoroscopyOptions& options = {});

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// A C-arm view: the X-ray source-to-detector axis after rotating about the patient by
/// `lao_rad` (positive: left anterior oblique, negative: RAO) and `cranial_rad` (positive:
/// cranial, negative: caudal). At 0, 0 it is the anterior-posterior view (the detector in
/// front of the patient, looking posterior, +y), superior up, the patient's left on the right.
View c_arm_view(double lao_rad, double cranial_rad);

}  // namespace gwsim::render
