#pragma once
// Lumen segmentation of contrast CT / bright-lumen MR angiograms: an intensity window, seeded
// 3D region growing (or the largest connected component), hole filling and a small
// morphological clean-up. The paper (Zhou et al. 2010, sec. 1.1) segments the vessel from CT
// by region growing before meshing; this is that step, plus an automatic window.
//
// Everything runs on flat uint8/uint32 buffers with breadth-first searches over a flat queue
// and separable morphology, multithreaded where it pays: a 512 x 512 x 400 volume takes seconds.

#include <gwsim/core/volume.h>

#include <Eigen/Core>

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace gwsim::segmentation {

/// How the window is chosen when SegmentationOptions gives neither bound.
enum class AutoWindow {
  /// Three-class Otsu on the whole histogram (thresholds a < b) gives two candidate windows,
  /// [a, b) and [b, +inf): the lumen is the middle class of a CT with bone, the top class of
  /// a bright-lumen MRA. The candidate component is picked as described at segment_lumen.
  MultiOtsu,
  /// Two-level Otsu: Otsu on the whole histogram, then Otsu again above that threshold;
  /// window [t2, +inf). Good when the lumen is the brightest, small class (MRA, CTA without bone).
  UpperOtsu,
  /// Plain Otsu on the whole histogram: window [t, +inf).
  Otsu,
  /// Needs a seed (else falls back to MultiOtsu): mean +- seed_sigma_k * sd of the voxels
  /// within seed_radius_mm of the seed.
  SeedStatistics,
};

/// "multi-otsu", "upper-otsu", "otsu", "seed-statistics".
std::string to_string(AutoWindow method);

/// Options of segment_lumen. Intensities are in the image's units (HU for CT).
struct SegmentationOptions {
  std::optional<double> window_low;   ///< keep voxels with value >= low (unset: automatic)
  std::optional<double> window_high;  ///< and value <= high (unset: automatic / +inf)
  /// Seed point (mm, world LPS). With a seed the lumen is the region grown from it; without,
  /// the largest connected component inside the window.
  std::optional<Eigen::Vector3d> seed_mm;
  int connectivity = 26;          ///< 6 (faces) or 26 (faces, edges, corners)
  bool fill_holes = true;         ///< fill cavities not connected to the volume border (3D)
  bool fill_holes_slicewise = false;  ///< also fill holes in each axial (k) slice
  int opening_radius_vox = 1;     ///< morphological opening before component selection (0: none)
  int closing_radius_vox = 1;     ///< morphological closing after it (0: none)
  /// Without a seed: components of at least this many voxels are kept besides the largest
  /// (0: the largest only). With a seed: ignored.
  std::size_t min_component_voxels = 0;
  AutoWindow auto_window = AutoWindow::MultiOtsu;
  /// Automatic windows only: after a first segmentation, move the lower bound to the midpoint
  /// between the lumen's median intensity and the median of a shell 1.5-3 mm outside it
  /// (the 50% partial-volume level, where the wall is), then segment again.
  bool refine_window = true;
  /// Without a seed: components larger than this fraction of the grid are not lumen
  /// candidates (the body / soft-tissue class).
  double max_component_fraction = 0.15;
  double seed_radius_mm = 2.0;    ///< SeedStatistics: neighbourhood radius
  double seed_sigma_k = 3.0;      ///< SeedStatistics: half-width in standard deviations
  int histogram_bins = 256;       ///< Otsu histogram resolution
};

/// What segment_lumen did, for the CLI's JSON summary.
struct SegmentationResult {
  Mask mask;                        ///< 1 inside the lumen
  double window_low = 0.0;          ///< window used (image units)
  double window_high = 0.0;         ///< +inf when unbounded
  std::string window_method;        ///< "given", "multi-otsu", "upper-otsu", "otsu", "seed-statistics"
  bool window_refined = false;      ///< the lower bound was moved by refine_window
  std::optional<Index3> seed_voxel; ///< the voxel grown from (may be a neighbour of the seed's)
  std::size_t components_in_window = 0;  ///< seed-free: candidate components considered
  double tubularity = 0.0;          ///< seed-free: S^3/V^2 of the chosen component (voxel faces)
  std::size_t voxels = 0;           ///< voxels in the mask
  double volume_mm3 = 0.0;          ///< voxels * voxel volume
};

/// Segments the lumen: window -> opening -> component -> (window refinement, again) ->
/// closing -> hole filling.
///
/// Component: with a seed, the region grown from the seed's voxel (or its nearest window
/// voxel among its 26 neighbours). Without a seed, the "most tubular large component": among
/// the components of every candidate window, those over max_component_fraction of the grid
/// are dropped (the body), then those under 20% of the largest remaining one (noise, small
/// vessels), and of the rest the one with the largest S^3/V^2 (S = exposed voxel faces,
/// V = voxels; 36*pi for a ball, 216 for a cube, 8*pi*L/R for a tube) wins: an elongated
/// vessel tree beats a compact bone block of similar size. A given window is one candidate.
///
/// Throws InvalidInputError for an empty/inconsistent image ("image"), a bad option (named by
/// its field: "connectivity", "window_low", ...), a seed outside the grid or whose voxel and
/// its 26 neighbours are all outside the window ("seed"). An empty window (nothing selected)
/// returns an empty mask, not an error.
SegmentationResult segment_lumen(const ImageVolume& image, const SegmentationOptions& options = {});

/// A candidate intensity window (what segment_lumen starts from before any refinement).
struct WindowChoice {
  double low = 0.0;
  double high = 0.0;  ///< +inf when unbounded
  std::string method;
};
/// The candidate windows: the given one, or those of options.auto_window (MultiOtsu: two).
/// Throws InvalidInputError ("window_low"/"window_high") for NaN or low > high.
std::vector<WindowChoice> candidate_windows(const ImageVolume& image, const SegmentationOptions& options = {});

/// Reading an existing label map or level set as the mask.
struct LabelMaskOptions {
  enum class Rule {
    AnyNonzero,   ///< value != 0
    Labels,       ///< value equals one of `labels` (rounded to the nearest integer)
    NegativeInside,  ///< level set: value < level (default 0)
  };
  Rule rule = Rule::AnyNonzero;
  std::vector<int> labels;  ///< for Rule::Labels, non-empty
  double level = 0.0;       ///< for Rule::NegativeInside
};
/// The mask of a label/level-set volume. NaN voxels are outside. Throws InvalidInputError
/// ("labels") for Rule::Labels with no labels, ("image") for an inconsistent volume.
Mask mask_from_labels(const ImageVolume& image, const LabelMaskOptions& options = {});

// ---- building blocks ------------------------------------------------------------------

/// Otsu threshold (maximum between-class variance) of the voxels with value >= min_value
/// (NaN ignored), on a `bins`-bin histogram. Voxels >= the returned value form the upper
/// class. Returns min over the values when fewer than two distinct values remain.
double otsu_threshold(const ImageVolume& image, double min_value = -1e300, int bins = 256);

/// Multi-level Otsu: `classes - 1` thresholds (ascending) maximizing the between-class
/// variance over voxels >= min_value. classes 2..4 (else InvalidInputError "classes").
std::vector<double> multi_otsu_thresholds(const ImageVolume& image, int classes, double min_value = -1e300,
                                          int bins = 128);

/// Voxels with low <= value <= high (NaN outside).
Mask threshold(const ImageVolume& image, double low, double high);

/// Connected components of the set voxels: labels 1..n (0 background), sizes[l] = voxels of
/// label l (sizes[0] = 0), labelled in order of their first voxel. connectivity 6 or 26.
struct Components {
  Volume<std::uint32_t> labels;
  std::vector<std::size_t> sizes;
  std::vector<std::size_t> first_voxel;  ///< linear index of each label's first voxel ([0] unused)
  std::size_t count() const { return sizes.empty() ? 0 : sizes.size() - 1; }
};
Components connected_components(const Mask& mask, int connectivity = 26);

/// The largest connected component (ties: the first). Empty in, empty out.
Mask largest_component(const Mask& mask, int connectivity = 26);

/// Components of at least `min_voxels` voxels.
Mask remove_small_components(const Mask& mask, std::size_t min_voxels, int connectivity = 26);

/// The component containing voxel `seed` (flood fill); empty when that voxel is not set.
/// Throws InvalidInputError ("seed") when the voxel is outside the grid.
Mask region_grow(const Mask& mask, const Index3& seed, int connectivity = 26);

/// Fills the background cavities not connected (6-connected background) to the volume border.
Mask fill_holes(const Mask& mask);
/// The same in each 2D slice orthogonal to `axis` (0, 1 or 2; 4-connected background).
Mask fill_holes_slicewise(const Mask& mask, int axis = 2);

/// Binary erosion / dilation by a (2r+1)^3 voxel box, separable and O(n) per axis whatever r;
/// neighbours outside the grid are ignored (a vessel cut by the border is not eroded there).
Mask erode(const Mask& mask, int radius_vox);
Mask dilate(const Mask& mask, int radius_vox);
Mask opening(const Mask& mask, int radius_vox);  ///< dilate(erode(mask))
Mask closing(const Mask& mask, int radius_vox);  ///< erode(dilate(mask))

}  // namespace gwsim::segmentation
