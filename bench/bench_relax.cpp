// Relaxation time (gwsim::relax, CHOLMOD interior point) against IPOPT on the same problem.
//
// Fixture: a long helical tube (helix radius 20 mm, pitch 30 mm, lumen radius 2.5 mm, wall
// distance from its centerline via relax::CenterlineWallDistance); the start wire follows the
// axis pushed 1 mm toward the outer side. l = 1 mm, r = 0.4 mm, k = 10 N*mm/rad^2, k_h = 1 N/mm.
//   build-relax/bench/bench_relax --benchmark_filter=Gwsim   (gwsim only)
// Counters: E0 / E = energy before / after (N*mm), it = iterations, fact = factorisations.

#include <gwsim/relax/relax.h>

#include <gwsim/segmentation/phantom.h>

#include "../tests/relax/ipopt_reference.h"
#include "../tests/relax/relax_fixtures.h"

#include <benchmark/benchmark.h>

#include <cmath>
#include <map>
#include <memory>

using namespace gwsim;
using Eigen::Vector3d;

namespace {

constexpr double kHelixRadius = 20, kPitch = 30, kLumen = 2.5;

Vector3d helix(double t) { return {kHelixRadius * std::cos(t), kHelixRadius * std::sin(t), kPitch / (2 * M_PI) * t}; }

struct Fixture {
  std::unique_ptr<relax::CenterlineWallDistance> wall;
  navigation::Guidewire wire;
};

const Fixture& fixture(int segments) {
  static std::map<int, Fixture> cache;
  auto it = cache.find(segments);
  if (it != cache.end()) return it->second;
  const double speed = std::hypot(kHelixRadius, kPitch / (2 * M_PI));
  const double t_end = (segments + 20) / speed;
  segmentation::TubeBranch b;
  for (double t = 0; t <= t_end; t += 0.01) {
    b.axis_mm.push_back(helix(t));
    b.radius_mm.push_back(kLumen);
  }
  segmentation::TubeModel tube{{b}};
  Fixture f;
  f.wall = std::make_unique<relax::CenterlineWallDistance>(tube.centerline());
  const navigation::WireProperties p = relax::fixtures::test_wire(segments, 1e-6, 1000);
  f.wire = relax::fixtures::wire_along(p, [speed](double s) {
    const double t = s / speed;
    return Vector3d(helix(t) + std::min(1.0, s / 5.0) * Vector3d(std::cos(t), std::sin(t), 0));
  });
  return cache.emplace(segments, std::move(f)).first->second;
}

void BM_RelaxGwsim(benchmark::State& state) {
  const Fixture& f = fixture(static_cast<int>(state.range(0)));
  relax::RelaxResult res;
  for (auto _ : state) {
    res = relax::relax(f.wire, *f.wall);
    benchmark::DoNotOptimize(res.energy_after_nmm);
  }
  state.counters["E0"] = res.energy_before_nmm;
  state.counters["E"] = res.energy_after_nmm;
  state.counters["it"] = res.iterations;
  state.counters["fact"] = res.factorizations;
  state.counters["viol_mm"] = res.max_wall_violation_mm;
  state.counters["converged"] = res.status == relax::RelaxStatus::Converged ? 1 : 0;
}

void BM_RelaxIpopt(benchmark::State& state) {
  const Fixture& f = fixture(static_cast<int>(state.range(0)));
  relax::ipopt_reference::Result res;
  for (auto _ : state) {
    res = relax::ipopt_reference::solve(f.wire, *f.wall);
    benchmark::DoNotOptimize(res.energy_nmm);
  }
  state.counters["E"] = res.energy_nmm;
  state.counters["it"] = res.iterations;
  state.counters["solved"] = res.solved ? 1 : 0;
}

}  // namespace

BENCHMARK(BM_RelaxGwsim)->Arg(50)->Arg(100)->Arg(300)->Arg(500)->Arg(1000)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_RelaxIpopt)->Arg(50)->Arg(100)->Arg(300)->Arg(500)->Unit(benchmark::kMillisecond)->Iterations(1);

BENCHMARK_MAIN();
