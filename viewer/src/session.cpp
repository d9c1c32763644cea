// The GL-free simulation session behind `gwsim view`.
#include <gwsim/core/error.h>
#include <gwsim/core/file_util.h>
#include <gwsim/geometry/surface.h>
#include <gwsim/navigation/collision.h>
#include <gwsim/segmentation/phantom.h>
#include <gwsim/viewer/session.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <numbers>
#include <ostream>
#include <sstream>

namespace gwsim::viewer {

namespace {

using Clock = std::chrono::steady_clock;
double ms_since(Clock::time_point t0) { return std::chrono::duration<double, std::milli>(Clock::now() - t0).count(); }

std::string exact(double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

// Moller-Trumbore; returns the ray parameter t > 0 of the hit or +inf.
double ray_triangle(const Eigen::Vector3d& o, const Eigen::Vector3d& d, const Eigen::Vector3d& a,
                    const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  const Eigen::Vector3d e1 = b - a, e2 = c - a;
  const Eigen::Vector3d pv = d.cross(e2);
  const double det = e1.dot(pv);
  if (std::abs(det) < 1e-14) return std::numeric_limits<double>::infinity();
  const double inv = 1.0 / det;
  const Eigen::Vector3d tv = o - a;
  const double u = tv.dot(pv) * inv;
  if (u < 0 || u > 1) return std::numeric_limits<double>::infinity();
  const Eigen::Vector3d qv = tv.cross(e1);
  const double v = d.dot(qv) * inv;
  if (v < 0 || u + v > 1) return std::numeric_limits<double>::infinity();
  const double t = e2.dot(qv) * inv;
  return t > 0 ? t : std::numeric_limits<double>::infinity();
}

double distance_to_ray(const Eigen::Vector3d& p, const Eigen::Vector3d& o, const Eigen::Vector3d& d) {
  const double t = std::max(0.0, (p - o).dot(d));
  return (o + t * d - p).norm();
}

}  // namespace

VesselCase phantom_case(double spacing_mm) {
  if (!(spacing_mm >= 0.2 && spacing_mm <= 2.0)) throw InvalidInputError("spacing_mm", "must be in [0.2, 2] mm");
  const segmentation::TubeModel model = segmentation::paper_phantom();
  VesselCase vessel;
  vessel.lumen = segmentation::rasterize(model, segmentation::grid_for(model, spacing_mm, 2.0));
  geometry::SurfaceOptions surface;
  surface.target_edge_mm = std::max(0.8, 1.6 * spacing_mm);
  vessel.wall = geometry::surface_from_mask(vessel.lumen, surface);
  vessel.centerline = model.centerline();
  vessel.description = "generated phantom (paper_phantom, " + exact(spacing_mm) + " mm voxels)";
  return vessel;
}

int default_entry_end(const VesselCase& vessel) {
  if (!vessel.centerline) return -1;
  const auto ends = vessel.centerline->end_nodes();
  if (ends.empty()) return -1;
  // The paper phantom's trunk starts at its lowest-x end; for other vessels the first end.
  const segmentation::TubeModel model = segmentation::paper_phantom();
  const Eigen::Vector3d trunk_start = model.branches.front().axis_mm.front();
  int best = ends.front();
  double best_d = std::numeric_limits<double>::infinity();
  for (int e : ends) {
    const double d = (vessel.centerline->nodes[e].position_mm - trunk_start).norm();
    if (d < best_d) best_d = d, best = e;
  }
  return best_d < 5.0 ? best : ends.front();
}

struct Session::Impl {
  const VesselCase& vessel;
  SessionSetup setup;
  navigation::WireProperties properties;
  navigation::NavigationOptions nav_options;
  selection::Entry entry;
  std::unique_ptr<navigation::Navigator> navigator;
  std::unique_ptr<navigation::CollisionDetector> contact;
  std::unique_ptr<relax::MeshWallDistance> wall_distance;
  navigation::Guidewire wire;
  std::optional<relax::RelaxResult> relaxed;
  std::vector<navigation::WireCommand> commands;
  navigation::StepStats last_stats;
  ActionTimings timings;
  navigation::BlockedVerdict verdict;
  std::vector<EnergySample> energy;
  int actions = 0;
  int collisions = 0, cancellations = 0, ap_events = 0;

  Impl(const VesselCase& v, const SessionSetup& s)
      : vessel(v), setup(s), properties(s.wire), nav_options(s.navigation), entry(s.entry) {
    navigation::validate(properties);
    check_entry(entry);
    contact = navigation::make_collision_detector(navigation::CollisionBackend::Cpu, vessel.wall);
    build_navigator(nav_options);
    restart();
  }

  static void check_entry(const selection::Entry& e) {
    if (!e.point_mm.allFinite()) throw InvalidInputError("entry.point_mm", "not finite");
    if (!e.direction.allFinite() || e.direction.norm() < 1e-12)
      throw InvalidInputError("entry.direction", "zero or not finite");
  }

  void build_navigator(const navigation::NavigationOptions& o) {
    const Centerline* cl = vessel.centerline ? &*vessel.centerline : nullptr;
    navigator = std::make_unique<navigation::Navigator>(vessel.wall, vessel.lumen, cl, o);
    nav_options = o;
  }

  void clear_record() {
    commands.clear();
    verdict = {};
    energy.clear();
    collisions = cancellations = ap_events = 0;
    relaxed.reset();
  }

  // A fresh wire at depth 0 at the entry, settled: the state run_script starts from.
  void restart() {
    clear_record();
    wire = navigation::make_guidewire(properties, entry.point_mm, entry.direction.normalized(), 0.0);
    const auto t0 = Clock::now();
    last_stats = navigator->settle(wire);
    note(last_stats, ms_since(t0), 0.0);
  }

  void note(const navigation::StepStats& st, double total_ms, double relax_ms) {
    last_stats = st;
    timings.detection_ms = st.detection_ms;
    timings.cancellation_ms = st.cancellation_ms;
    timings.relaxation_ms = relax_ms;
    timings.total_ms = total_ms;
    collisions += st.collisions;
    cancellations += st.cancellations;
    ap_events += st.ap_events;
    if (st.blocked()) verdict = st.verdict;
    ++actions;
    energy.push_back({actions, wire.insertion_depth_mm, navigation::bending_energy(wire)});
    if (energy.size() > std::max<std::size_t>(setup.energy_history_size, 2))
      energy.erase(energy.begin(), energy.begin() + static_cast<std::ptrdiff_t>(energy.size() - setup.energy_history_size));
  }

  navigation::StepStats run(const navigation::WireCommand& c) {
    relaxed.reset();
    const auto t0 = Clock::now();
    navigation::StepStats st;
    switch (c.kind) {
      case navigation::WireCommand::Kind::Push: st = navigator->push(wire, c.value); break;
      case navigation::WireCommand::Kind::Pull: st = navigator->pull(wire, c.value); break;
      case navigation::WireCommand::Kind::Twist: st = navigator->twist(wire, c.value); break;
    }
    commands.push_back(c);
    note(st, ms_since(t0), 0.0);
    return st;
  }

  // Same depth and twist with new properties / navigator: replayable as push + twist from 0.
  void rebuild() {
    const double depth = std::min(wire.insertion_depth_mm, navigation::wire_length_mm(properties));
    const double twist = wire.twist_rad;
    restart();
    if (depth > 0) run({navigation::WireCommand::Kind::Push, depth});
    if (twist != 0.0) run({navigation::WireCommand::Kind::Twist, twist});
  }
};

Session::Session(const VesselCase& vessel, const SessionSetup& setup) : impl_(std::make_unique<Impl>(vessel, setup)) {
  push_speed_mm_per_s = setup.push_speed_mm_per_s;
  twist_speed_rad_per_s = setup.twist_speed_rad_per_s;
}
Session::~Session() = default;

navigation::StepStats Session::push(double length_mm) {
  if (!std::isfinite(length_mm) || length_mm < 0) throw InvalidInputError("push", "length must be finite and >= 0");
  return impl_->run({navigation::WireCommand::Kind::Push, length_mm});
}
navigation::StepStats Session::pull(double length_mm) {
  if (!std::isfinite(length_mm) || length_mm < 0) throw InvalidInputError("pull", "length must be finite and >= 0");
  return impl_->run({navigation::WireCommand::Kind::Pull, length_mm});
}
navigation::StepStats Session::twist(double angle_rad) {
  if (!std::isfinite(angle_rad)) throw InvalidInputError("twist", "angle must be finite");
  return impl_->run({navigation::WireCommand::Kind::Twist, angle_rad});
}
navigation::StepStats Session::step_one() {
  return push(std::min(impl_->nav_options.step_mm, impl_->properties.segment_length_mm));
}

const relax::RelaxResult& Session::relax_now() {
  Impl& m = *impl_;
  if (!m.wall_distance) m.wall_distance = std::make_unique<relax::MeshWallDistance>(m.vessel.wall);
  const auto t0 = Clock::now();
  relax::RelaxResult r = relax::relax(m.wire, *m.wall_distance);
  const double ms = ms_since(t0);
  m.timings = ActionTimings{0.0, 0.0, ms, ms};
  m.relaxed = std::move(r);
  return *m.relaxed;
}

void Session::reset() { impl_->restart(); }

void Session::set_wire_properties(const navigation::WireProperties& properties) {
  navigation::validate(properties);
  impl_->properties = properties;
  impl_->rebuild();
}

void Session::set_backend(navigation::CollisionBackend backend) {
  navigation::NavigationOptions o = impl_->nav_options;
  o.backend = backend;
  impl_->build_navigator(o);  // throws before changing anything when Gl is unavailable
  impl_->rebuild();
}

void Session::set_entry(const selection::Entry& entry) {
  Impl::check_entry(entry);
  impl_->entry = entry;
  impl_->entry.direction.normalize();
  impl_->restart();
}

void Session::set_entry_at_end(int end_node) {
  if (!impl_->vessel.centerline) throw InvalidInputError("entry", "the case has no centerline");
  set_entry(selection::entry_at_end(*impl_->vessel.centerline, end_node));
}

bool Session::pick_entry(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction_in) {
  if (!origin.allFinite() || !direction_in.allFinite() || direction_in.norm() < 1e-12) return false;
  const Eigen::Vector3d d = direction_in.normalized();
  const VesselCase& v = impl_->vessel;
  if (v.centerline) {
    int best = -1;
    double best_along = std::numeric_limits<double>::infinity();
    for (int e : v.centerline->end_nodes()) {
      const auto& node = v.centerline->nodes[e];
      if (distance_to_ray(node.position_mm, origin, d) <= std::max(node.radius_mm, 2.0)) {
        const double along = (node.position_mm - origin).dot(d);
        if (along < best_along) best_along = along, best = e;
      }
    }
    if (best >= 0) {
      set_entry_at_end(best);
      return true;
    }
  }
  double t_hit = std::numeric_limits<double>::infinity();
  for (const auto& f : v.wall.faces)
    t_hit = std::min(t_hit, ray_triangle(origin, d, v.wall.vertices[f[0]], v.wall.vertices[f[1]], v.wall.vertices[f[2]]));
  if (!std::isfinite(t_hit)) return false;
  const Eigen::Vector3d hit = origin + t_hit * d;
  selection::Entry e;
  if (v.centerline && !v.centerline->branches.empty()) {
    const Centerline& cl = *v.centerline;
    const CenterlinePoint q = nearest_point(cl, hit);
    if (q.branch < 0) return false;
    const auto& ids = cl.branches[q.branch].nodes;
    const Eigen::Vector3d a = cl.nodes[ids[q.segment]].position_mm, b = cl.nodes[ids[q.segment + 1]].position_mm;
    e.point_mm = a + q.t * (b - a);
    // Into the vessel: away from the branch end nearer to the picked point, by arclength.
    double before = 0, total = 0;
    for (std::size_t k = 0; k + 1 < ids.size(); ++k) {
      const double len = (cl.nodes[ids[k + 1]].position_mm - cl.nodes[ids[k]].position_mm).norm();
      if (static_cast<int>(k) < q.segment) before += len;
      if (static_cast<int>(k) == q.segment) before += q.t * len;
      total += len;
    }
    e.direction = before <= 0.5 * total ? Eigen::Vector3d(b - a) : Eigen::Vector3d(a - b);
    if (e.direction.norm() < 1e-12) return false;
  } else {
    e.point_mm = hit + 2.0 * impl_->properties.radius_mm * d;
    e.direction = d;
  }
  set_entry(e);
  return true;
}

void Session::advance(double dt_s, int push_direction, int twist_direction) {
  if (!(dt_s > 0) || !std::isfinite(dt_s)) return;
  dt_s = std::min(dt_s, 0.1);  // a stalled frame must not become one huge push
  if (push_direction > 0) push(push_speed_mm_per_s * dt_s);
  if (push_direction < 0) pull(push_speed_mm_per_s * dt_s);
  if (twist_direction != 0) twist((twist_direction > 0 ? 1.0 : -1.0) * twist_speed_rad_per_s * dt_s);
}

const VesselCase& Session::vessel() const { return impl_->vessel; }
const navigation::Guidewire& Session::wire() const { return impl_->wire; }
const navigation::Guidewire& Session::display_wire() const {
  return impl_->relaxed ? impl_->relaxed->wire : impl_->wire;
}
bool Session::showing_relaxed() const { return impl_->relaxed.has_value(); }
const navigation::WireProperties& Session::wire_properties() const { return impl_->properties; }
const navigation::NavigationOptions& Session::navigation_options() const { return impl_->nav_options; }
const selection::Entry& Session::entry() const { return impl_->entry; }
navigation::Navigator& Session::navigator() { return *impl_->navigator; }
const std::vector<navigation::WireCommand>& Session::commands() const { return impl_->commands; }

std::string Session::script_text() const {
  const Impl& m = *impl_;
  std::ostringstream s;
  s << "# gwsim view session: " << m.vessel.description << "\n";
  s << "# entry " << exact(m.entry.point_mm.x()) << "," << exact(m.entry.point_mm.y()) << ","
    << exact(m.entry.point_mm.z()) << " direction " << exact(m.entry.direction.x()) << ","
    << exact(m.entry.direction.y()) << "," << exact(m.entry.direction.z()) << ", backend "
    << navigation::to_string(m.nav_options.backend) << "\n";
  std::string wire_json = navigation::wire_properties_to_json(m.properties);
  std::replace(wire_json.begin(), wire_json.end(), '\n', ' ');  // one comment line
  s << "# wire " << wire_json << "\n";
  s << "# replay: gwsim navigate <case options> --entry <entry> --direction <direction> --wire <this>.wire.json "
       "--collision "
    << navigation::to_string(m.nav_options.backend) << " --script <this> --out <folder>\n";
  for (const auto& c : m.commands) {
    switch (c.kind) {
      case navigation::WireCommand::Kind::Push: s << "push " << exact(c.value) << " mm\n"; break;
      case navigation::WireCommand::Kind::Pull: s << "pull " << exact(c.value) << " mm\n"; break;
      case navigation::WireCommand::Kind::Twist: s << "twist " << exact(c.value) << " rad\n"; break;
    }
  }
  return s.str();
}

void Session::save_script(const std::string& path) const {
  const std::string text = script_text();
  write_file_atomically(path, [&](std::ostream& out) { out << text; });
  std::filesystem::path wire_path = path;
  wire_path.replace_extension(".wire.json");
  navigation::write_wire_properties(wire_path, impl_->properties);
}

void Session::play(const std::vector<navigation::WireCommand>& commands) {
  for (const auto& c : commands) {
    switch (c.kind) {
      case navigation::WireCommand::Kind::Push: push(c.value); break;
      case navigation::WireCommand::Kind::Pull: pull(c.value); break;
      case navigation::WireCommand::Kind::Twist: twist(c.value); break;
    }
  }
}

const navigation::StepStats& Session::last_stats() const { return impl_->last_stats; }
const ActionTimings& Session::last_timings() const { return impl_->timings; }
const navigation::BlockedVerdict& Session::last_verdict() const { return impl_->verdict; }

std::string Session::verdict_text() const {
  const auto& v = impl_->verdict;
  if (!v.blocked) return "ok";
  std::string s = "blocked at segment " + std::to_string(v.segment);
  if (!v.nearest_branch_name.empty()) s += " (" + v.nearest_branch_name + ")";
  else if (v.nearest_branch >= 0) s += " (branch " + std::to_string(v.nearest_branch) + ")";
  s += ": " + navigation::to_string(v.reason);
  return s;
}

const std::vector<EnergySample>& Session::energy_history() const { return impl_->energy; }
int Session::actions() const { return impl_->actions; }
int Session::total_collisions() const { return impl_->collisions; }
int Session::total_cancellations() const { return impl_->cancellations; }
int Session::total_ap_events() const { return impl_->ap_events; }

std::vector<std::uint8_t> Session::contact_segments() const {
  const navigation::Guidewire& w = display_wire();
  const int n = w.segment_count();
  std::vector<std::uint8_t> out(static_cast<std::size_t>(n), 0);
  for (int i = 0; i < n; ++i) {
    const double s0 = navigation::joint_arclength_mm(w, i), s1 = navigation::joint_arclength_mm(w, i + 1);
    if (s1 <= 1e-9) continue;
    navigation::SegmentVolume v;
    v.start_mm = s0 >= 0 ? w.joint_positions_mm[i] : w.insertion_point_mm;
    v.end_mm = w.joint_positions_mm[i + 1];
    v.radius_mm = w.properties.radius_mm + impl_->setup.contact_margin_mm;
    if ((v.end_mm - v.start_mm).norm() <= 1e-9) continue;
    out[i] = impl_->contact->collides(v) ? 1 : 0;
  }
  return out;
}

std::vector<double> Session::segment_energies() const { return navigation::joint_energies(display_wire()); }

}  // namespace gwsim::viewer
