#pragma once
// Headless PNG renders of what gwsim computes: the vessel wall (semi-transparent), centerlines
// and wires, from one or more views laid out as a grid in one image.
//
// Rendering uses OpenGL 4.5 core through EGL (see gl_context.h); OpenCV stays inside render/src.
// World frame LPS, millimetres: +x patient left, +y posterior, +z superior.

#include <gwsim/core/centerline.h>
#include <gwsim/core/mesh.h>

#include <Eigen/Core>

#include <cstdint>
#include <filesystem>
#include <span>
#include <string>
#include <vector>

namespace gwsim::render {

/// An sRGB colour, each channel 0..1.
struct Colour {
  double r = 1.0, g = 1.0, b = 1.0;
};

/// A surface drawn semi-transparent with two-sided diffuse lighting; triangles are sorted back
/// to front per view, so nested or self-overlapping walls blend in the right order.
struct SceneMesh {
  TriangleMesh mesh;
  Colour colour{0.85, 0.25, 0.25};
  double opacity = 0.35;  ///< 0 (invisible) .. 1 (opaque)
};

/// A centerline graph drawn as lines of constant screen width.
struct SceneCenterline {
  Centerline centerline;
  Colour colour{0.1, 0.3, 0.9};
  double line_width_px = 2.0;  ///< in output pixels
};

/// A wire: a polyline through its joints drawn as an opaque tube with rounded joints.
struct SceneWire {
  std::vector<Eigen::Vector3d> joints_mm;  ///< at least 2 to draw anything
  double radius_mm = 0.3;
  Colour colour{0.1, 0.1, 0.1};
  /// Optional colour per segment (joints_mm.size() - 1 entries, e.g. from heat_colour of the
  /// joint energy or a contact flag); empty: every segment in `colour`.
  std::vector<Colour> segment_colours;
};

/// Everything drawn. Meshes are drawn after the opaque wires and centerlines.
struct Scene {
  std::vector<SceneMesh> meshes;
  std::vector<SceneCenterline> centerlines;
  std::vector<SceneWire> wires;
};

/// A camera: it looks along `direction` with `up` pointing up in the image, auto-fitted to the
/// bounding box of the scene (plus RenderOptions::margin_fraction).
struct View {
  Eigen::Vector3d direction{0, 1, 0};  ///< viewing direction (world), need not be unit length
  Eigen::Vector3d up{0, 0, 1};         ///< world up; must not be parallel to direction
  bool perspective = false;            ///< false: orthographic
  double field_of_view_rad = 0.6;      ///< vertical, perspective only
  std::string caption;                 ///< drawn in the view's top-left corner when non-empty
};

/// Anterior view (looking posterior, +y), superior up: the patient's left on the image's right.
View front_view();
/// Left lateral view (looking from the patient's left toward the right, -x), superior up.
View side_view();
/// Superior view (looking down the body, -z), anterior up.
View top_view();

struct RenderOptions {
  int width_px = 800;    ///< per view
  int height_px = 800;   ///< per view
  std::vector<View> views{front_view()};
  int columns = 0;       ///< grid columns; 0: ceil(sqrt(views))
  Colour background{1.0, 1.0, 1.0};
  double margin_fraction = 0.05;  ///< empty border around the fitted bounding box, per side
  int supersample = 2;            ///< render at this multiple and downsample (antialiasing), 1..4
  int tube_sides = 16;            ///< wire tube tessellation around the axis
  double caption_scale = 0.6;     ///< OpenCV Hershey font scale
  Colour caption_colour{0.0, 0.0, 0.0};
};

/// An 8-bit RGB image, rows top to bottom, 3 bytes per pixel.
struct Image {
  int width = 0;
  int height = 0;
  std::vector<std::uint8_t> rgb;
  /// Pixel (x right, y down); precondition 0 <= x < width, 0 <= y < height.
  Colour at(int x, int y) const;
};

/// Renders `scene` from every view of `options` into one image: views in a grid of
/// `columns` columns, each width_px x height_px. Throws GlUnavailableError when no GL context
/// can be opened, InvalidInputError for bad options (non-positive size, no view, parallel
/// direction/up, non-finite points, segment_colours of the wrong length, > 16384 px).
/// An empty scene renders as background.
Image render_scene(const Scene& scene, const RenderOptions& options = {});

/// render_scene written as a PNG at `path` (atomically: write_file_atomically). Throws as
/// render_scene, IoError when the file cannot be written.
void render_scene_png(const std::filesystem::path& path, const Scene& scene, const RenderOptions& options = {});

/// Writes an Image as PNG atomically (IoError on failure).
void write_png(const std::filesystem::path& path, const Image& image);

/// A blue-cyan-green-yellow-red ramp for t in 0..1 (clamped), e.g. wire energy per segment.
Colour heat_colour(double t);

/// Colours for `values` mapped linearly from [lo, hi] to heat_colour; lo == hi maps to 0.5.
std::vector<Colour> heat_colours(std::span<const double> values, double lo, double hi);

}  // namespace gwsim::render
