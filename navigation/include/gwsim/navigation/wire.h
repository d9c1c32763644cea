#pragma once
// The multibody guidewire / catheter model (paper section 1.2, after Guilloux & Haigron 2006).
//
// The wire is a chain of N rigid cylinders ("segments") of length l and radius r. Segment i
// runs from joint position p_i to p_{i+1}; p_0 is the proximal end, p_N the tip. Joint i
// (1 <= i < N) is a 2-DOF pivot: segment i is segment i-1 rotated by the rotation vector
//   omega_i = theta_x * e1_{i-1} + theta_y * e2_{i-1}
// where (e1, e2, t) is segment i-1's frame (t its unit direction). The frames are carried
// along the chain by these rotations (no twist about t), so the bend angle between segments
// i-1 and i is exactly |theta_i| = hypot(theta_x, theta_y).
//
// Insertion: the wire slides through a fixed insertion point P0 along a fixed direction d0
// (the introducer sheath). `insertion_depth_mm` of wire lies past P0; the rest is inside the
// sheath, straight along d0. A segment whose start lies at or behind P0 is held on the axis
// (the paper's fixed first segment), i.e. its joint angle is 0; joints past P0 are free.
//
// Strength (paper: theta_max): each free joint satisfies |theta_i - rest_i| <= theta_max_rad
// (the bend away from the rest shape, isotropic in the two pivots: a box limit on theta_x and
// theta_y separately would make the strength depend on the twist of the frame).
//
// Bending energy of joint i:  E_i = 1/2 * k * |theta_i - rest_i|^2     (N*mm)
// with k = `stiffness` in N*mm/rad^2 per joint. For a rod of flexural rigidity EI (N*mm^2)
// discretised at segment length l, k = EI / l. The total energy is the sum over joints 1..N-1
// (joints held straight in the sheath count too: a shaped tip straightened by the sheath
// stores energy).

#include <Eigen/Core>

#include <filesystem>
#include <string>
#include <vector>

namespace gwsim::navigation {

/// Tip shape: the rest angles of the distal joints.
enum class TipShape {
  Straight,  ///< all rest angles 0
  Angled,    ///< `angle_rad` shared equally by the last `segments` joints
  JShaped,   ///< constant rest curvature `curvature_per_mm` over the last `length_mm`
};

struct TipProperties {
  TipShape shape = TipShape::Straight;
  double angle_rad = 0.0;         ///< Angled: total rest bend of the tip (rad)
  int segments = 1;               ///< Angled: number of distal joints carrying it (>= 1)
  double curvature_per_mm = 0.0;  ///< JShaped: rest curvature (1/mm); each joint gets curvature*l
  double length_mm = 0.0;         ///< JShaped: curved length; joints = round(length_mm / l)
};

/// "Home spring" parameters of the later relaxation stage (paper section 1.5 and Table 1,
/// whose values are not in the available text). Carried here, not used by navigation.
struct HomeSpringParameters {
  double home_spring_stiffness = 1.0;  ///< spring between a joint and its zero-bending position (N/mm)
  double damping = 0.5;                ///< velocity damping per iteration, 0..1 (for an explicit dynamic
                                       ///< integration; relax::relax, a static solver, does not use it)
  double time_step_s = 1e-3;           ///< integration step (s) (dynamic integration only; not used by
                                       ///< relax::relax)
  int max_iterations = 2000;           ///< iteration cap of the relaxation
  double tolerance_mm = 1e-3;          ///< stop when no joint moves more than this per iteration (mm)
};

/// Material and geometry of a guidewire or catheter.
struct WireProperties {
  double segment_length_mm = 2.0;  ///< l: rigid segment length (mm)
  double radius_mm = 0.45;         ///< r: wire radius (mm); 0.035" wire = 0.445 mm
  double theta_max_rad = 0.35;     ///< strength: maximum bend of a joint away from rest (rad)
  double stiffness = 10.0;         ///< k: joint bending stiffness (N*mm/rad^2), k = EI / l
  int segment_count = 50;          ///< N: segments in the whole wire (wire length = N * l)
  TipProperties tip;
  HomeSpringParameters home_springs;
};

/// Total wire length N * l (mm).
inline double wire_length_mm(const WireProperties& p) { return p.segment_count * p.segment_length_mm; }

/// Throws InvalidInputError naming the field when a property is out of range
/// (l, r, k, theta_max must be finite and positive (k >= 0), theta_max < pi, 2 <= N <= 100000, ...).
void validate(const WireProperties& properties);

/// JSON form:
/// {"segment_length_mm": 2, "radius_mm": 0.45, "theta_max_rad": 0.35 | "theta_max_deg": 20,
///  "stiffness": 10, "segment_count": 50 | "length_mm": 100,
///  "tip": {"shape": "straight"|"angled"|"j", "angle_rad"|"angle_deg": .., "segments": 3,
///          "curvature_per_mm": .., "length_mm": ..},
///  "home_springs": {"home_spring_stiffness": .., "damping": .., "time_step_s": ..,
///                   "max_iterations": .., "tolerance_mm": ..}}
/// Missing fields keep their defaults; unknown fields are refused. Throws InvalidInputError
/// "<source>: <field>: <reason>" for bad JSON, wrong types, out-of-range values.
WireProperties wire_properties_from_json(const std::string& json_text, const std::string& source = "wire");
/// Canonical JSON (radians, segment_count), readable by wire_properties_from_json.
std::string wire_properties_to_json(const WireProperties& properties);
/// File forms (read_file_bytes / write_file_atomically; IoError on OS failures).
WireProperties read_wire_properties(const std::filesystem::path& path);
void write_wire_properties(const std::filesystem::path& path, const WireProperties& properties);

/// State of a wire in the vessel: a plain value (copy it to keep a snapshot).
struct Guidewire {
  WireProperties properties;
  Eigen::Vector3d insertion_point_mm{0, 0, 0};   ///< P0 (world, mm)
  Eigen::Vector3d insertion_direction{0, 0, 1};  ///< d0, unit, pointing into the vessel
  Eigen::Vector3d insertion_normal{1, 0, 0};     ///< e1 of the sheath frame, unit, _|_ d0; a shaped tip
                                                 ///< at twist 0 bends toward it
  double insertion_depth_mm = 0.0;               ///< wire length past P0, 0..N*l
  double twist_rad = 0.0;                        ///< rotation applied at the proximal end about d0
  /// Size N. [i] = (theta_x, theta_y) of segment i relative to segment i-1 (rad); [0] is always 0
  /// (segment 0 relative to the sheath frame).
  std::vector<Eigen::Vector2d> joint_angles_rad;
  /// Size N+1: p_0 (proximal end) .. p_N (tip), world mm. Kept consistent by update_positions().
  std::vector<Eigen::Vector3d> joint_positions_mm;

  int segment_count() const { return static_cast<int>(joint_angles_rad.size()); }
};

/// A wire of `properties` with `depth_mm` past `point_mm` along `direction` (normalised),
/// free joints at their rest angles. `normal` fixes the frame (projected _|_ direction); a zero
/// normal picks a deterministic one. Throws InvalidInputError for bad properties, a zero
/// direction, a non-finite point or a depth outside 0..N*l.
Guidewire make_guidewire(const WireProperties& properties, const Eigen::Vector3d& point_mm,
                         const Eigen::Vector3d& direction, double depth_mm,
                         const Eigen::Vector3d& normal = Eigen::Vector3d::Zero());

/// Segment frame: columns e1, e2, t (t = unit segment direction).
using SegmentFrame = Eigen::Matrix3d;

/// Forward kinematics: joint positions p_0..p_N from the angles, depth and insertion frame.
/// p_0 = P0 - (N*l - depth) * d0; segment i starts at p_i with frame frames[i].
std::vector<Eigen::Vector3d> forward_kinematics(const Guidewire& wire, std::vector<SegmentFrame>* frames = nullptr);
/// Recomputes wire.joint_positions_mm from the angles.
void update_positions(Guidewire& wire);
/// Inverse kinematics: the joint angles that reproduce `positions` (N+1 points, consecutive
/// points l apart up to rounding; segment 0 is measured against the sheath frame, so [0] is 0 only
/// when segment 0 lies along d0). Exact inverse of forward_kinematics for bends < pi.
/// Throws InvalidInputError for a wrong count or coincident points.
std::vector<Eigen::Vector2d> angles_from_positions(const Guidewire& wire, const std::vector<Eigen::Vector3d>& positions);

/// Arclength of joint position p_i past the insertion point (mm): i*l - (N*l - depth). <= 0 in the sheath.
double joint_arclength_mm(const Guidewire& wire, int joint);
/// First joint past the insertion point (arclength > 0): joints >= it are free; N when none.
int first_free_joint(const Guidewire& wire);
/// First segment with any part past the insertion point (its end is past it); N when none.
int first_inside_segment(const Guidewire& wire);

/// Rest angle of joint i (rad, in segment i-1's frame), the tip shape rotated by the twist.
Eigen::Vector2d rest_angle(const Guidewire& wire, int joint);
/// Rest angle before twist (twist 0): the tip bends toward +e1 (theta_y > 0).
double rest_bend_rad(const WireProperties& properties, int joint);

/// Twist (rad, in (-pi, pi], to pass to Navigator::twist) that turns the shaped tip's rest bend
/// toward `target_direction` (world; only its part _|_ to the segment before the tip counts).
/// The tip's bend plane is measured in the frame of the last segment before the first shaped
/// joint, as the wire lies now; the resulting rotation is exact when that segment does not move
/// while twisting (the tip is free). 0 for a straight tip, a zero-length target or a target along
/// that segment. Throws InvalidInputError for a non-finite target.
double twist_toward(const Guidewire& wire, const Eigen::Vector3d& target_direction);

/// E_i = 1/2 k |theta_i - rest_i|^2 for i = 0..N-1 ([0] is 0), N*mm.
std::vector<double> joint_energies(const Guidewire& wire);
/// Sum of joint_energies (N*mm).
double bending_energy(const Guidewire& wire);
/// Largest |theta_i - rest_i| over the free joints (rad).
double max_free_joint_deviation(const Guidewire& wire);

}  // namespace gwsim::navigation
