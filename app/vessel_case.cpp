#include "vessel_case.h"

#include "pipeline.h"

#include <gwsim/core/error.h>
#include <gwsim/geometry/centerline_io.h>
#include <gwsim/geometry/mesh_io.h>
#include <gwsim/geometry/mesh_mask.h>
#include <gwsim/segmentation/image_io.h>
#include <gwsim/segmentation/segment.h>

#include <cmath>

namespace gwsim::app {

namespace fs = std::filesystem;

void add_case_options(CLI::App* cmd, CaseCli& cli) {
  cmd->add_option("--case", cli.case_dir, "A `gwsim pipeline` output folder (surface.stl, mask.mha, centerline.json)")
      ->group("Vessel");
  cmd->add_option("--mesh", cli.mesh, "Vessel wall surface")->group("Vessel");
  cmd->add_option("--mask", cli.mask, "Lumen mask / label volume")->group("Vessel");
  cmd->add_option("--mask-rule", cli.mask_rule, "Lumen voxels of --mask: nonzero, levelset, or labels 1,2")
      ->capture_default_str()
      ->group("Vessel");
  cmd->add_option("--mask-voxel", cli.mask_voxel_mm, "Without --mask: voxel size of the mask made from the closed mesh (mm)")
      ->capture_default_str()
      ->group("Vessel");
  cmd->add_option("--centerline", cli.centerline, "Centerline (.vtp .json .mrk.json)")->group("Vessel");
  cmd->add_option("--input-frame", cli.input_frame, "Frame of the mesh/centerline files: lps or ras")
      ->capture_default_str()
      ->group("Vessel");
}

VesselCase load_case(const CaseCli& cli) {
  VesselCase vessel;
  fs::path mesh = cli.mesh, mask = cli.mask, centerline = cli.centerline;
  if (!cli.case_dir.empty()) {
    const fs::path dir = cli.case_dir;
    if (mesh.empty()) mesh = dir / "surface.stl";
    if (mask.empty()) mask = dir / "mask.mha";
    if (centerline.empty() && fs::exists(dir / "centerline.json")) centerline = dir / "centerline.json";
  }
  if (mesh.empty()) throw InvalidInputError("--mesh", "give --mesh (or --case, a pipeline output folder)");
  geometry::MeshReadOptions mro;
  mro.file_frame = geometry::parse_frame(cli.input_frame, "--input-frame");
  vessel.wall = geometry::read_mesh(mesh, mro);
  if (!mask.empty()) {
    vessel.lumen = segmentation::mask_from_labels(segmentation::read_volume(mask),
                                                  parse_label_rule(cli.mask_rule, "--mask-rule"));
  } else {
    if (!analyze_topology(vessel.wall).watertight())
      throw InvalidInputError("--mask", "the lumen mask is needed: give --mask (or --case); " + mesh.string() +
                                            " is not closed, so no mask can be made from it");
    if (!(cli.mask_voxel_mm > 0.05) || !std::isfinite(cli.mask_voxel_mm))
      throw InvalidInputError("--mask-voxel", "must be > 0.05 mm");
    vessel.lumen = geometry::mask_from_closed_mesh(vessel.wall, cli.mask_voxel_mm);
  }
  if (!centerline.empty()) {
    geometry::CenterlineReadOptions cro;
    cro.file_frame = mro.file_frame;
    vessel.centerline = geometry::read_centerline(centerline, cro);
  }
  vessel.description = mesh.string();
  return vessel;
}

void add_entry_options(CLI::App* cmd, EntryCli& cli) {
  cmd->add_option("--entry", cli.entry, "Insertion point x,y,z (mm)")->group("Entry");
  cmd->add_option("--direction", cli.direction, "Insertion direction x,y,z (into the vessel)")->group("Entry");
  cmd->add_option("--entry-end", cli.entry_end, "Enter at this centerline end node instead")->group("Entry");
  cmd->add_option("--entry-inset", cli.entry_inset_mm, "With --entry-end: start this far inside (mm; default radius)")
      ->group("Entry");
}

Entry resolve_entry(const EntryCli& cli, const VesselCase& vessel) {
  if (cli.entry_end >= 0) {
    if (!vessel.centerline) throw InvalidInputError("--entry-end", "needs a centerline (--centerline or --case)");
    return entry_at_end(*vessel.centerline, cli.entry_end, cli.entry_inset_mm);
  }
  if (cli.entry.empty() || cli.direction.empty())
    throw InvalidInputError("--entry", "give --entry and --direction, or --entry-end");
  Entry e;
  e.point_mm = parse_vec3(cli.entry, "--entry");
  e.direction = parse_vec3(cli.direction, "--direction");
  if (e.direction.norm() < 1e-12) throw InvalidInputError("--direction", "must not be zero");
  e.direction.normalize();
  return e;
}

}  // namespace gwsim::app
