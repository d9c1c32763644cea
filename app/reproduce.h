#pragma once
// `gwsim reproduce`: the experiments of the paper's section 2 (Zhou et al. 2010): a wire of N
// segments inserted with each (theta_max, l) of a grid into a phantom and a patient vessel, its
// bending energy before and after the home-spring relaxation (Tables 2 and 3, Figs. 9 and 10),
// and the cost of collision detection, cancellation and relaxation next to the paper's figures.

#include "cli_common.h"
#include "navigate_run.h"

#include <gwsim/core/centerline.h>
#include <gwsim/core/mesh.h>
#include <gwsim/render/render.h>

#include <nlohmann/json.hpp>

#include <filesystem>
#include <string>
#include <vector>

namespace gwsim::app {

/// The cases `reproduce` knows.
/// generated: the paper-style CT phantom (segmentation::make_paper_phantom) through the pipeline
///            (segment_lumen, surface_from_mask, centerline_from_surface): Table 2 / Fig. 9.
/// beamadapter: <data>/beamadapter/phantom.obj (a tube maze with open ends; the lumen mask is the
///            union of the extracted centerline's inscribed spheres): Table 2 / Fig. 9.
/// vmtk:      <data>/vmtk-aorta (closed RAS surface, level-set mask, VMTK centerline): the patient
///            vessel of Table 3 / Fig. 10.
inline const std::vector<std::string>& reproduce_case_names() {
  static const std::vector<std::string> names{"generated", "beamadapter", "vmtk"};
  return names;
}

struct ReproduceOptions {
  std::vector<std::string> cases = reproduce_case_names();
  std::vector<double> theta_max_deg{10, 20, 30};   ///< joint strength grid (degrees, 0 < . < 90)
  std::vector<double> segment_length_mm{1, 2, 3};  ///< segment length grid (mm, 0.2 .. 20)
  int segments = 50;                               ///< N, segments of the wire (paper: 50)
  double wire_radius_mm = 0.4;
  bool quick = false;        ///< fewer timing repetitions, smaller figures (for tests)
  bool render = true;        ///< write the Fig. 9 / Fig. 10 PNG grids (skipped without GL)
  std::filesystem::path data_dir;  ///< the shared data folder (beamadapter/, vmtk-aorta/)
};

/// Throws InvalidInputError naming the option (--cases, --theta-max-deg, --segment-length-mm,
/// --segments, --data) when a value is out of range or unknown.
void validate(const ReproduceOptions& options);

/// The shared data folder: $GWSIM_SHARED_DATA, else the first shared/data found beside an
/// ancestor of the working folder or of the executable; empty when none exists.
std::filesystem::path default_shared_data_dir();

/// Runs every case and grid configuration, writes into `out`: table2.csv/.md, table3.csv/.md,
/// runs.csv, wires.json, fig9-<case>.png, fig10-vmtk.png, timings.json/.md, summary.json.
/// Returns the summary (also written). Cases whose data is absent are skipped with a note.
nlohmann::ordered_json run_reproduce(const ReproduceOptions& options, StagedOutput& out, Progress& progress);

/// A camera looking along the thinnest axis of the wall's bounding box, the widest axis across
/// (superior up when that is not the depth): the whole vessel fills the picture.
render::View fitted_view(const TriangleMesh& wall);

}  // namespace gwsim::app
