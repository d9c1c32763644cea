// Relaxation time (gwsim::relax, CHOLMOD interior point) against IPOPT on the same problem.
//
// Fixtures (each for 50, 100, 500, 1000 segments):
//   helix    a long helical tube (helix radius 20 mm, pitch 30 mm, lumen radius 2.5 mm, wall
//            distance from its centerline via relax::CenterlineWallDistance); the start wire follows
//            the axis pushed 1 mm toward the outer side. l = 1 mm (the wire grows with N).
//   phantom  the generated paper phantom (segmentation::paper_phantom, analytic tube model), wall
//            distance relax::CenterlineWallDistance of its analytic centerline.
//   vmtk     the patient aorta of ../shared/data/vmtk-aorta: relax::MeshWallDistance of
//            aorta-surface.stl (RAS -> LPS), as `gwsim reproduce` builds its wall distance.
//   vmtk_cl  the same aorta, relax::CenterlineWallDistance of aorta-centerline.vtp (VMTK radii).
// On phantom / vmtk the wire is laid along the centerline from the free end of the widest branch
// to the farthest end (the longest route), with l = 0.9 route length / N so that every N fits;
// k = 10 N*mm^2 / l (a fixed EI), k_h = 1 N/mm, r = 0.4 mm, theta_max = 0.35 rad, step tolerance
// 1e-6 mm. Only segment 0 is held. The shared-data cases report an error when the data is absent.
//   build-*/bench/bench_relax --benchmark_filter=Gwsim   (gwsim only)
//   build-*/bench/bench_relax --benchmark_filter='/vmtk/'  (one fixture)
// IPOPT does not finish vmtk_cl/1000 within 4 minutes and fails on phantom/500 (3000 iterations,
// 150 s): filter those out for a quick run.
// Counters: E0 / E = energy before / after (N*mm), it = iterations, fact = factorisations,
// viol_mm = largest approach past r (the relaxation's report), fine_viol_mm = the same sampled
// every micrometre (relax::fine_wall_violation_mm, independent of the solver's search), l_mm =
// segment length.
// BM_WallQuery/<fixture>: one exact WallDistance::evaluate (value and gradient) at the points a
// relaxation of the 500-segment wire visits (joints and midpoints, 0.3 mm jitter).
// MeshWallDistance fills its candidate grid as it is queried: the first relaxation on a wall pays
// for the cells it visits, later ones reuse them. The timed runs (gwsim and IPOPT alike) follow
// an untimed one of their own on the shared wall, so that they see warm caches whatever ran
// before; cold_ms is one gwsim relaxation on a new wall (the cost of a first relaxation).

#include <gwsim/relax/relax.h>

#include <gwsim/core/centerline.h>
#include <gwsim/geometry/centerline_io.h>
#include <gwsim/geometry/mesh_io.h>
#include <gwsim/segmentation/phantom.h>

#include "../tests/relax/ipopt_reference.h"
#include "../tests/relax/relax_fixtures.h"

#include <benchmark/benchmark.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <string>

using namespace gwsim;
using Eigen::Vector3d;

namespace {

constexpr double kHelixRadius = 20, kPitch = 30, kLumen = 2.5;

Vector3d helix(double t) { return {kHelixRadius * std::cos(t), kHelixRadius * std::sin(t), kPitch / (2 * M_PI) * t}; }

struct Fixture {
  std::shared_ptr<const relax::WallDistance> wall;
  // A new wall of the same vessel, with empty caches (the cold_ms counter).
  std::function<std::shared_ptr<const relax::WallDistance>()> fresh_wall;
  navigation::Guidewire wire;
  std::string missing;  // non-empty: the shared data this fixture needs is absent
};

Fixture helix_fixture(int segments) {
  const double speed = std::hypot(kHelixRadius, kPitch / (2 * M_PI));
  const double t_end = (segments + 20) / speed;
  segmentation::TubeBranch b;
  for (double t = 0; t <= t_end; t += 0.01) {
    b.axis_mm.push_back(helix(t));
    b.radius_mm.push_back(kLumen);
  }
  segmentation::TubeModel tube{{b}};
  Fixture f;
  const Centerline cl = tube.centerline();
  f.fresh_wall = [cl] { return std::make_shared<relax::CenterlineWallDistance>(cl); };
  f.wall = f.fresh_wall();
  const navigation::WireProperties p = relax::fixtures::test_wire(segments, 1e-6, 1000);
  f.wire = relax::fixtures::wire_along(p, [speed](double s) {
    const double t = s / speed;
    return Vector3d(helix(t) + std::min(1.0, s / 5.0) * Vector3d(std::cos(t), std::sin(t), 0));
  });
  return f;
}

const std::filesystem::path kData = GWSIM_SHARED_DATA_DIR;

Fixture route_fixture(const std::string& name, int segments) {
  Fixture f;
  if (name == "phantom") {
    static const Centerline cl = segmentation::paper_phantom().centerline();
    f.fresh_wall = [] { return std::make_shared<relax::CenterlineWallDistance>(cl); };
    static const auto wall = f.fresh_wall();
    f.wall = wall;
    f.wire = relax::fixtures::wire_on_route(relax::fixtures::longest_route(cl), segments);
    return f;
  }
  const auto surface = kData / "vmtk-aorta" / "aorta-surface.stl";
  const auto centerline = kData / "vmtk-aorta" / "aorta-centerline.vtp";
  if (!std::filesystem::exists(surface) || !std::filesystem::exists(centerline)) {
    f.missing = "shared data absent: " + surface.string();
    return f;
  }
  static const Centerline cl = [&] {
    geometry::CenterlineReadOptions o;
    o.file_frame = geometry::Frame::RAS;
    return geometry::read_centerline(centerline, o);
  }();
  if (name == "vmtk") {
    static const TriangleMesh mesh = [&] {
      geometry::MeshReadOptions o;
      o.file_frame = geometry::Frame::RAS;
      return geometry::read_mesh(surface, o);
    }();
    f.fresh_wall = [] { return std::make_shared<relax::MeshWallDistance>(mesh, relax::MeshSign::FaceNormals); };
    static const auto wall = f.fresh_wall();
    f.wall = wall;
  } else {
    f.fresh_wall = [] { return std::make_shared<relax::CenterlineWallDistance>(cl); };
    static const auto wall = f.fresh_wall();
    f.wall = wall;
  }
  f.wire = relax::fixtures::wire_on_route(relax::fixtures::longest_route(cl), segments);
  return f;
}

const Fixture& fixture(const std::string& name, int segments) {
  static std::map<std::pair<std::string, int>, Fixture> cache;
  const auto key = std::make_pair(name, segments);
  auto it = cache.find(key);
  if (it != cache.end()) return it->second;
  return cache.emplace(key, name == "helix" ? helix_fixture(segments) : route_fixture(name, segments))
      .first->second;
}

void relax_gwsim(benchmark::State& state, const std::string& name) {
  const Fixture& f = fixture(name, static_cast<int>(state.range(0)));
  if (!f.missing.empty()) {
    state.SkipWithError(f.missing.c_str());
    return;
  }
  // Cold: one relaxation on a new wall (a mesh wall fills its candidate cells on first use).
  // Then one untimed on the shared wall, so that the timed runs all see the same warm caches
  // whichever benchmarks ran before (IPOPT's likewise).
  const auto fresh = f.fresh_wall();
  const auto t0 = std::chrono::steady_clock::now();
  relax::RelaxResult res = relax::relax(f.wire, *fresh);
  const double cold_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  res = relax::relax(f.wire, *f.wall);
  for (auto _ : state) {
    res = relax::relax(f.wire, *f.wall);
    // The whole result ("+m"): on a lone double GCC 12's "+m,r" form writes garbage back into it
    // (google/benchmark#903), which the counters below would read.
    benchmark::DoNotOptimize(res);
  }
  state.counters["cold_ms"] = cold_ms;
  state.counters["E0"] = res.energy_before_nmm;
  state.counters["E"] = res.energy_after_nmm;
  state.counters["it"] = res.iterations;
  state.counters["fact"] = res.factorizations;
  state.counters["viol_mm"] = res.max_wall_violation_mm;
  state.counters["fine_viol_mm"] = relax::fine_wall_violation_mm(res.wire, *f.wall);
  state.counters["l_mm"] = f.wire.properties.segment_length_mm;
  state.counters["converged"] = res.status == relax::RelaxStatus::Converged ? 1 : 0;
}

void relax_ipopt(benchmark::State& state, const std::string& name) {
  const Fixture& f = fixture(name, static_cast<int>(state.range(0)));
  if (!f.missing.empty()) {
    state.SkipWithError(f.missing.c_str());
    return;
  }
  relax::ipopt_reference::Result res = relax::ipopt_reference::solve(f.wire, *f.wall);  // warm caches (above)
  for (auto _ : state) {
    res = relax::ipopt_reference::solve(f.wire, *f.wall);
    benchmark::DoNotOptimize(res);  // not res.energy_nmm: see relax_gwsim
  }
  state.counters["E"] = res.energy_nmm;
  state.counters["it"] = res.iterations;
  state.counters["viol_mm"] = relax::max_wall_violation_mm(res.wire, *f.wall);
  state.counters["solved"] = res.solved ? 1 : 0;
}

// Cost of one wall-distance query (value and gradient) at points the relaxation visits: the
// joints of the 500-segment fixture wire and points between them, 0.3 mm jittered (fixed seed).
void wall_query(benchmark::State& state, const std::string& name) {
  const Fixture& f = fixture(name, 500);
  if (!f.missing.empty()) {
    state.SkipWithError(f.missing.c_str());
    return;
  }
  std::vector<Vector3d> points;
  std::uint64_t seed = 12345;
  auto jitter = [&seed] {
    seed = seed * 6364136223846793005ULL + 1442695040888963407ULL;
    return (static_cast<double>(seed >> 11) / 9007199254740992.0 - 0.5) * 0.6;
  };
  const auto& joints = f.wire.joint_positions_mm;
  for (std::size_t i = 0; i + 1 < joints.size(); ++i)
    for (double u : {0.0, 0.5}) points.push_back((1 - u) * joints[i] + u * joints[i + 1] + Vector3d(jitter(), jitter(), jitter()));
  double sum = 0;
  for (auto _ : state) {
    for (const Vector3d& p : points) {
      Vector3d g;
      sum += f.wall->evaluate(p, &g);
    }
  }
  benchmark::DoNotOptimize(sum);
  state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(points.size()));
  state.counters["ns_per_query"] = benchmark::Counter(static_cast<double>(state.iterations() * points.size()),
                                                      benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
}

}  // namespace

int main(int argc, char** argv) {
  for (const std::string name : {"helix", "phantom", "vmtk", "vmtk_cl"})
    benchmark::RegisterBenchmark(("BM_WallQuery/" + name).c_str(), wall_query, name)->Unit(benchmark::kMicrosecond);
  for (const std::string name : {"helix", "phantom", "vmtk", "vmtk_cl"}) {
    benchmark::RegisterBenchmark(("BM_RelaxGwsim/" + name).c_str(), relax_gwsim, name)
        ->Arg(50)->Arg(100)->Arg(500)->Arg(1000)->Unit(benchmark::kMillisecond);
    benchmark::RegisterBenchmark(("BM_RelaxIpopt/" + name).c_str(), relax_ipopt, name)
        ->Arg(50)->Arg(100)->Arg(500)->Arg(1000)->Unit(benchmark::kMillisecond)->Iterations(1);
  }
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
