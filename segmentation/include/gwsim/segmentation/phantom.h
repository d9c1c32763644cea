#pragma once
// Analytic vessel models ("tube trees") and synthetic CT phantoms with known answers.
//
// A TubeModel is a union of swept spheres along polylines (one per branch), with a radius
// per axis point. It gives the ground truth for every stage: its signed distance is the
// analytic wall, its axes are the analytic centerline, its rasterisation the true mask.
// The paper's phantom (its Fig. 8) is a tube with a bifurcation, curvature and a stenosis.

#include <gwsim/core/centerline.h>
#include <gwsim/core/volume.h>

#include <Eigen/Core>

#include <cstdint>
#include <string>
#include <vector>

namespace gwsim::segmentation {

/// One tube: a polyline axis (mm) with a lumen radius (mm) at each axis point.
struct TubeBranch {
  std::vector<Eigen::Vector3d> axis_mm;
  std::vector<double> radius_mm;  ///< same size as axis_mm, > 0
  std::string name;
};

/// A union of tubes. Branches that meet share an axis point (a bifurcation).
struct TubeModel {
  std::vector<TubeBranch> branches;

  /// Signed distance to the wall (mm): negative inside the lumen. Exact for constant
  /// radius; for tapering tubes the distance to the swept sphere at the nearest axis point.
  double signed_distance(const Eigen::Vector3d& p_mm) const;
  bool inside(const Eigen::Vector3d& p_mm) const { return signed_distance(p_mm) < 0.0; }
  /// The analytic centerline: one branch per tube, nodes at the axis points, shared
  /// nodes where branches meet (axis points closer than 1e-6 mm are merged).
  Centerline centerline() const;
  /// Bounding box of all swept spheres (mm).
  void bounds(Eigen::Vector3d& min_mm, Eigen::Vector3d& max_mm) const;
};

/// Straight tube along +z from `start_mm`, `length_mm` long, constant radius.
TubeModel straight_tube(double length_mm, double radius_mm,
                        const Eigen::Vector3d& start_mm = Eigen::Vector3d::Zero(), int samples = 64);

/// Torus segment in the xy-plane: axis a circular arc of radius `bend_radius_mm` about the
/// origin from angle 0 to `arc_rad`, lumen radius `radius_mm`.
TubeModel torus_tube(double bend_radius_mm, double radius_mm, double arc_rad, int samples = 128);

/// Y bifurcation: a trunk along +z of `trunk_length_mm`, then two daughters of
/// `branch_length_mm` leaving at ±`half_angle_rad` in the xz-plane.
TubeModel y_bifurcation(double trunk_length_mm, double branch_length_mm, double half_angle_rad,
                        double trunk_radius_mm, double branch_radius_mm, int samples = 64);

/// The paper-style phantom (Fig. 8): a curved trunk with a 50% stenosis, a bifurcation into a
/// wide curved main branch and a narrow side branch. About 120 x 60 x 40 mm.
TubeModel paper_phantom();

/// A sampling grid: dims, spacing and origin (identity direction) covering `model` plus a margin.
/// Throws InvalidInputError ("spacing_mm") for a non-positive spacing or a grid over 2^31 voxels.
Volume<float> grid_for(const TubeModel& model, double spacing_mm, double margin_mm = 4.0);

/// A grid of exactly `dims` voxels covering `model` plus a margin (identity direction; the
/// spacing per axis is the covered extent / (dims - 1), so it may be anisotropic). For
/// benchmark-sized phantoms, e.g. {512, 512, 400}. Throws InvalidInputError ("dims").
Volume<float> grid_with_dims(const TubeModel& model, const Index3& dims, double margin_mm = 4.0);

/// Signed distance (mm) of every voxel centre of `grid` to the model's wall, computed only in
/// a band: values are exact where they are below `band_mm` and clamped to `band_mm` elsewhere
/// (far from the vessel). Multithreaded, per-segment culling: a 512^2 x 400 grid takes seconds.
template <class T>
Volume<float> signed_distance_volume(const TubeModel& model, const Volume<T>& grid, double band_mm);

/// Ground-truth mask: voxel centres with signed_distance < 0. Same grid as `grid`.
template <class T>
Mask rasterize(const TubeModel& model, const Volume<T>& grid);

/// CT synthesis options (Hounsfield-like units).
struct CtPhantomOptions {
  double lumen_hu = 350.0;        ///< contrast-filled lumen
  double tissue_hu = 40.0;        ///< surrounding soft tissue
  double wall_blur_mm = 0.6;      ///< partial-volume blur across the wall (sigma, mm)
  double noise_sigma_hu = 25.0;   ///< Gaussian noise
  std::uint64_t noise_seed = 1;   ///< deterministic noise
  bool add_bone = true;           ///< a bright bone-like slab away from the vessel (distractor)
  double bone_hu = 800.0;         ///< bone slab intensity (brighter than the lumen)
  double bone_clearance_mm = 5.0; ///< the slab keeps at least this distance from the wall
};

/// The bone slab synthesize_ct adds (when add_bone): voxels of `grid` inside a bar in the
/// grid's corner (first 40% of x, last 22% of y, middle 20% of z) that are at least
/// bone_clearance_mm outside the wall. Exposed so tests can check a segmentation rejects it.
template <class T>
Mask bone_mask(const TubeModel& model, const Volume<T>& grid, const CtPhantomOptions& options = {});

/// A synthetic CT volume of the model on `grid`: smooth lumen/tissue transition, noise.
ImageVolume synthesize_ct(const TubeModel& model, const Volume<float>& grid, const CtPhantomOptions& options = {});

/// A phantom with its known answers.
struct Phantom {
  TubeModel model;
  ImageVolume ct;       ///< Hounsfield-like intensities
  Mask truth;           ///< rasterised lumen
  Centerline centerline;  ///< analytic axis
};

/// `model` sampled on `grid` (use grid_for / grid_with_dims) and turned into CT.
Phantom make_phantom(const TubeModel& model, const Volume<float>& grid, const CtPhantomOptions& options = {});

/// paper_phantom() sampled at `spacing_mm` and turned into CT.
Phantom make_paper_phantom(double spacing_mm = 0.5, const CtPhantomOptions& options = {});

/// paper_phantom() on a grid of exactly `dims` voxels (e.g. {512, 512, 400} for benchmarks).
Phantom make_paper_phantom(const Index3& dims, const CtPhantomOptions& options = {});

}  // namespace gwsim::segmentation
