#pragma once
// A vessel to navigate in, as the programs load it: the wall, the lumen mask and (optionally) the
// centerline.

#include <gwsim/core/centerline.h>
#include <gwsim/core/mesh.h>
#include <gwsim/core/volume.h>

#include <optional>
#include <string>

namespace gwsim::navigation {

struct VesselCase {
  TriangleMesh wall;                     ///< inner surface (mm, world), any winding
  Mask lumen;                            ///< lumen mask
  std::optional<Centerline> centerline;  ///< for verdicts, tie-breaks, routes and picking an end
  std::string description;               ///< where it came from
};

}  // namespace gwsim::navigation
