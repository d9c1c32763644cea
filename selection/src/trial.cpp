#include <gwsim/core/error.h>
#include <gwsim/selection/trial.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <optional>

namespace gwsim::selection {

namespace {

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

std::string branch_label(const Centerline& cl, int b) {
  if (b < 0) return "?";
  return cl.branches[b].name.empty() ? "branch " + std::to_string(b) : cl.branches[b].name;
}

std::string format(const char* f, double a, double b = 0.0) {
  char buf[200];
  std::snprintf(buf, sizeof buf, f, a, b);
  return buf;
}

double entry_inset(const Route& route, const Entry& entry) { return (entry.point_mm - route.points.front()).norm(); }

// Largest distance to the wall over a disk _|_ to the route at arclength s (radius 6 mm);
// infinity when the route point itself is outside the lumen (the centerline is wrong there, and
// says nothing about the vessel's width).
double local_lumen_radius(const Route& route, double s, const relax::WallDistance& wall) {
  const Eigen::Vector3d c = route_point(route, s);
  Eigen::Vector3d t = route_point(route, s + 0.5) - route_point(route, s - 0.5);
  if (t.norm() < 1e-9) t = Eigen::Vector3d::UnitZ();
  t.normalize();
  const Eigen::Vector3d a = (std::abs(t.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY()).cross(t).normalized();
  const Eigen::Vector3d b = t.cross(a);
  double best = -wall.signed_distance_mm(c);
  if (best <= 0.0) return std::numeric_limits<double>::infinity();
  for (int ring = 1; ring <= 24; ++ring)
    for (int k = 0; k < 16; ++k) {
      const double phi = 2.0 * 3.14159265358979 * k / 16, rho = 0.25 * ring;
      best = std::max(best, -wall.signed_distance_mm(c + rho * (std::cos(phi) * a + std::sin(phi) * b)));
    }
  return best;
}

}  // namespace

void NavigationTally::add(const navigation::StepStats& s, double sec) {
  ++calls;
  substeps += s.substeps;
  collisions += s.collisions;
  cancellations += s.cancellations;
  ap_events += s.ap_events;
  seconds += sec;
}

void NavigationTally::add(const NavigationTally& t) {
  calls += t.calls;
  substeps += t.substeps;
  collisions += t.collisions;
  cancellations += t.cancellations;
  ap_events += t.ap_events;
  seconds += t.seconds;
}

int segments_for_route(const Route& route, const Entry& entry, double l, double extra_mm) {
  if (!(l > 0)) throw InvalidInputError("segment_length_mm", "must be > 0");
  const double need = std::max(0.0, route.goal_arclength_mm - entry_inset(route, entry)) + extra_mm;
  return std::max(2, static_cast<int>(std::ceil(need / l)) + 1);
}

TrialResult run_trial(const VesselRef& vessel, const Route& route, const Entry& entry,
                      const navigation::WireProperties& props, const relax::WallDistance& wall_distance,
                      const TrialOptions& options) {
  if (!vessel.wall || !vessel.lumen || !vessel.centerline)
    throw InvalidInputError("trial", "the vessel needs a wall, a lumen mask and a centerline");
  if (route.points.size() < 2 || route.branches.empty()) throw InvalidInputError("trial", "the route is empty");
  navigation::validate(props);
  const auto trial_start = Clock::now();
  const Centerline& cl = *vessel.centerline;
  const double l = props.segment_length_mm;
  const double inset = entry_inset(route, entry);

  TrialResult r;
  r.goal_depth_mm = std::max(0.0, std::min(route.goal_arclength_mm - inset, (props.segment_count - 1) * l));
  const int goal_branch = route.point_branch[std::min<std::size_t>(
      route.points.size() - 1,
      static_cast<std::size_t>(std::lower_bound(route.arclength_mm.begin(), route.arclength_mm.end(), route.goal_arclength_mm) -
                               route.arclength_mm.begin()))];

  // A wire thicker than the lumen on the way cannot be suitable: say so before simulating. The
  // centerline's radius is the wall distance at its node, an underestimate where an automatic
  // skeleton runs off-centre; so a narrow node only counts when it is inside the lumen and no
  // point of the cross-section disk about it (up to 6 mm out) is farther than r from the wall.
  Narrowest narrow{0.0, 0.0, -1};
  for (double from = inset;;) {
    const Narrowest n = first_narrower(route, props.radius_mm, from, route.goal_arclength_mm);
    if (n.branch < 0) break;
    if (local_lumen_radius(route, n.arclength_mm, wall_distance) <= props.radius_mm) {
      narrow = n;
      break;
    }
    from = n.arclength_mm + 1e-6;
  }
  if (narrow.branch >= 0) {
    r.unsuitable_at_once = true;
    r.blocked = true;
    r.verdict.blocked = true;
    r.verdict.reason = navigation::BlockReason::WireThickerThanLumen;
    r.verdict.position_mm = route_point(route, narrow.arclength_mm);
    r.verdict.nearest_branch = narrow.branch;
    r.verdict.nearest_branch_name = cl.branches[narrow.branch].name;
    r.verdict.message = format("wire diameter %.2f mm is not less than the lumen diameter %.2f mm", 2 * props.radius_mm,
                               2 * narrow.radius_mm) +
                        " on " + branch_label(cl, narrow.branch) + format(", %.0f mm along the route", narrow.arclength_mm);
    r.outcome = "unsuitable: " + r.verdict.message;
    r.stop_position_mm = r.verdict.position_mm;
    r.stop_branch = narrow.branch;
    r.before = r.after = navigation::make_guidewire(props, entry.point_mm, entry.direction, 0.0);
    r.seconds = seconds_since(trial_start);
    return r;
  }

  navigation::NavigationOptions nav_options = options.navigation;
  if (nav_options.target_branch < 0) nav_options.target_branch = route.branches.back();
  r.target_branch = nav_options.target_branch;
  // Two navigators: twists are explored on copies of the wire with `probe`; the wire that is
  // kept only ever sees `kept`, which runs exactly the kept command list from its fresh state,
  // as navigation::run_script (and `gwsim navigate --script`) replays it. (A navigator carries
  // state from the wire it last moved, so explored copies must not touch the kept one.)
  navigation::Navigator kept(*vessel.wall, *vessel.lumen, &cl, nav_options);
  navigation::Navigator probe(*vessel.wall, *vessel.lumen, &cl, nav_options);
  auto note_block = [&](const navigation::StepStats& s) {
    if (s.blocked() && !r.blocked) {
      r.blocked = true;
      r.verdict = s.verdict;
    }
  };
  auto run_command = [&](navigation::Navigator& nav, navigation::Guidewire& w, const navigation::WireCommand& c,
                         NavigationTally& t) {
    const auto t0 = Clock::now();
    auto s = c.kind == navigation::WireCommand::Kind::Twist ? nav.twist(w, c.value) : nav.push(w, c.value);
    t.add(s, seconds_since(t0));
    return s;
  };
  auto push_command = [](const navigation::Guidewire& w, double depth) {
    return navigation::WireCommand{navigation::WireCommand::Kind::Push, depth - w.insertion_depth_mm};
  };
  // Kept commands: run on `kept`, recorded, counted.
  auto keep = [&](navigation::Guidewire& w, const navigation::WireCommand& c) {
    if (c.kind == navigation::WireCommand::Kind::Push && c.value <= 1e-9) return;
    note_block(run_command(kept, w, c, r.kept));
    r.commands.push_back(c);
  };

  navigation::Guidewire wire = navigation::make_guidewire(props, entry.point_mm, entry.direction, 0.0);
  {
    const auto t0 = Clock::now();
    auto s = kept.settle(wire);
    r.kept.add(s, seconds_since(t0));
    note_block(s);
  }
  for (std::size_t k = 0; k < route.fork_arclength_mm.size(); ++k) {
    const double fork_depth = route.fork_arclength_mm[k] - inset;
    if (options.twist_before_fork_mm.empty() || fork_depth - options.twist_before_fork_mm.front() >= r.goal_depth_mm) break;
    const int next_branch = route.branches[k + 1];
    const Eigen::Vector3d aim = route_point(route, route.fork_arclength_mm[k] + options.aim_past_fork_mm);
    const double probe_depth = std::min(r.goal_depth_mm, fork_depth + std::max(options.probe_past_fork_mm, 3.0 * l));
    // The first (place, twist) that leads the tip into the next branch wins; otherwise the one
    // whose tip ends nearest the route.
    struct Choice {
      double place_depth = 0, twist = 0;
    };
    std::optional<Choice> best;
    double best_score = std::numeric_limits<double>::infinity();
    bool found = false;
    for (double before : options.twist_before_fork_mm) {
      const double place = std::max(wire.insertion_depth_mm, fork_depth - before);
      navigation::Guidewire at_place = wire;
      const auto s0 = run_command(probe, at_place, push_command(at_place, place), r.all);
      const double twist_star = navigation::twist_toward(at_place, aim - at_place.joint_positions_mm.back());
      for (double offset : options.twist_offsets_rad) {
        navigation::Guidewire w = at_place;
        const double angle = twist_star + offset;
        auto s1 = run_command(probe, w, {navigation::WireCommand::Kind::Twist, angle}, r.all);
        auto s2 = run_command(probe, w, push_command(w, probe_depth), r.all);
        const bool clear = !s0.blocked() && !s1.blocked() && !s2.blocked();
        const Eigen::Vector3d& tip = w.joint_positions_mm.back();
        const bool ok = clear && nearest_point(cl, tip).branch == next_branch;
        const double score = (tip - route_point(route, inset + w.insertion_depth_mm)).norm() + (clear ? 0.0 : 1e3);
        if (ok || score < best_score) {
          best = Choice{place, angle};
          best_score = ok ? -1.0 : score;
        }
        if (ok) {
          found = true;
          break;
        }
      }
      if (found) break;
    }
    if (!best) break;  // no twist offsets configured
    keep(wire, push_command(wire, best->place_depth));
    keep(wire, {navigation::WireCommand::Kind::Twist, best->twist});
    keep(wire, push_command(wire, probe_depth));
    r.twists_rad.push_back(best->twist);
    // Judged on the kept wire itself (the explored copy ran on another navigator).
    if (!found || r.blocked || nearest_point(cl, wire.joint_positions_mm.back()).branch != next_branch) {
      r.left_route_at_fork = static_cast<int>(k);
      break;
    }
    ++r.forks_passed;
  }
  keep(wire, push_command(wire, r.goal_depth_mm));
  r.all.add(r.kept);
  r.before = wire;
  r.bending_before_nmm = navigation::bending_energy(wire);

  if (options.relax) {
    r.relaxed = relax::relax(wire, wall_distance, options.relax_options);
    r.after = r.relaxed.wire;
  } else {
    r.after = wire;
    r.relaxed.wire = wire;
    r.relaxed.status = relax::RelaxStatus::NothingToRelax;
  }
  r.bending_after_nmm = navigation::bending_energy(r.after);

  // Where the tip is and how the wire sits.
  const Eigen::Vector3d tip = r.after.joint_positions_mm.back();
  r.reached_depth_mm = r.after.insertion_depth_mm;
  r.route_progress_mm = project_to_route(route, tip).arclength_mm;
  r.tip_to_goal_mm = (tip - route.goal_mm).norm();
  r.tip_branch = nearest_point(cl, tip).branch;
  r.reached = r.tip_to_goal_mm <= route.tolerance_mm && r.tip_branch == goal_branch;
  const int first_free = navigation::first_free_joint(r.after);
  double sum = 0.0;
  int counted = 0;
  for (int i = first_free; i <= r.after.segment_count(); ++i) {
    const double d = project_to_route(route, r.after.joint_positions_mm[i]).distance_mm;
    sum += d;
    r.max_deviation_mm = std::max(r.max_deviation_mm, d);
    ++counted;
  }
  r.mean_deviation_mm = counted ? sum / counted : 0.0;
  for (int s = navigation::first_inside_segment(r.after); s < r.after.segment_count(); ++s) {
    const Eigen::Vector3d a = r.after.joint_positions_mm[s], b = r.after.joint_positions_mm[s + 1];
    double closest = std::numeric_limits<double>::infinity();
    for (int k = 0; k <= 4; ++k) closest = std::min(closest, -wall_distance.signed_distance_mm(a + (b - a) * (k / 4.0)));
    if (closest <= props.radius_mm + options.contact_gap_mm) ++r.wall_contacts;
  }

  auto at = [](const Eigen::Vector3d& p) {
    return format("(%.1f, %.1f, ", p.x(), p.y()) + format("%.1f) mm", p.z());
  };
  r.stop_position_mm = tip;
  r.stop_branch = r.tip_branch;
  if (r.reached) {
    r.outcome = "reached (tip " + format("%.1f mm from the goal)", r.tip_to_goal_mm);
  } else if (r.blocked) {
    r.outcome = "blocked: " + r.verdict.message;
    r.stop_position_mm = r.verdict.position_mm;
    r.stop_branch = r.verdict.nearest_branch;
  } else if (r.left_route_at_fork >= 0) {
    const int k = r.left_route_at_fork;
    r.stop_position_mm = route_point(route, route.fork_arclength_mm[k]);
    r.stop_branch = route.branches[k + 1];
    r.outcome = "did not enter " + branch_label(cl, route.branches[k + 1]) + " at the fork at " + at(r.stop_position_mm) +
                " (no twist led the tip in); the tip went into " + branch_label(cl, r.tip_branch);
  } else if (r.tip_branch != goal_branch) {
    r.outcome = "went into " + branch_label(cl, r.tip_branch) + " instead of " + branch_label(cl, goal_branch) +
                format(" (tip %.1f mm from the goal)", r.tip_to_goal_mm);
  } else {
    r.outcome = "stopped short: " + format("tip %.1f mm from the goal (tolerance %.1f mm)", r.tip_to_goal_mm, route.tolerance_mm);
  }
  r.seconds = seconds_since(trial_start);
  return r;
}

}  // namespace gwsim::selection
