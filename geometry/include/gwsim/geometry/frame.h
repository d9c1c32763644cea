#pragma once
// Patient coordinate frames at gwsim's file edges. Inside gwsim every position is LPS (mm);
// readers and writers convert from / to the frame a file is in.

#include <Eigen/Core>

#include <string>

namespace gwsim::geometry {

/// World frame of a file's coordinates.
/// LPS: +x left, +y posterior, +z superior (DICOM, ITK, gwsim's internal frame).
/// RAS: +x right, +y anterior, +z superior (3D Slicer models, VMTK surfaces/centerlines).
/// LPS <-> RAS negates x and y: a rotation by pi about z, so face orientation is kept.
enum class Frame { LPS, RAS };

/// Converts an LPS position (mm) to `frame` (identity for LPS). The conversion is its own
/// inverse, so `from_lps(f, to_lps(f, p)) == p` and either function converts both ways.
inline Eigen::Vector3d from_lps(Frame frame, const Eigen::Vector3d& p_lps) {
  return frame == Frame::RAS ? Eigen::Vector3d(-p_lps.x(), -p_lps.y(), p_lps.z()) : p_lps;
}
/// Converts a position (mm) given in `frame` to LPS.
inline Eigen::Vector3d to_lps(Frame frame, const Eigen::Vector3d& p) { return from_lps(frame, p); }

/// "LPS" or "RAS".
inline const char* to_string(Frame frame) { return frame == Frame::RAS ? "RAS" : "LPS"; }

/// Parses "LPS" / "RAS" (case-insensitive). Throws gwsim::InvalidInputError naming `field`
/// for anything else.
Frame parse_frame(const std::string& text, const std::string& field = "frame");

}  // namespace gwsim::geometry
