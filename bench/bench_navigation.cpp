// Navigation benchmarks: CPU exact collision query vs mesh size, collision cancellation, and a
// full push step (detection + cancellation + AP + tip recovery) for 50 and 100 segments.
// Goals: query <= 2 us median on 100k triangles; cancellation <= 50 us; >= 1000 steps/s at 100 segments.
//   build-nav/bench/bench_navigation --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
#include <gwsim/navigation/collision.h>
#include <gwsim/navigation/navigate.h>
#include <gwsim/segmentation/phantom.h>

#include <benchmark/benchmark.h>

#include "../tests/support/tube_mesh.h"

#include <cmath>
#include <map>
#include <memory>
#include <numbers>
#include <random>

using namespace gwsim;
using namespace gwsim::navigation;
using Eigen::Vector3d;

namespace {

constexpr double kPi = std::numbers::pi;

// Torus tube (bend radius R, lumen 3 mm, half a turn) tessellated to about `triangles`.
struct Vessel {
  segmentation::TubeModel model;
  TriangleMesh mesh;
  Mask mask;
  double bend_radius;
};

const Vessel& vessel(int triangles, double bend_radius = 30.0) {
  static std::map<std::pair<int, int>, std::unique_ptr<Vessel>> cache;
  auto& slot = cache[{triangles, static_cast<int>(bend_radius)}];
  if (!slot) {
    slot = std::make_unique<Vessel>();
    slot->bend_radius = bend_radius;
    slot->model = segmentation::torus_tube(bend_radius, 3.0, kPi, 256);
    const double length = bend_radius * kPi;
    // 2 * around * rings = triangles with rings/around ~ length / (2 pi r) * 2.
    const int around = std::max(12, static_cast<int>(std::sqrt(triangles / (2.0 * length / (2 * kPi * 3.0)))));
    const int rings = std::max(2, triangles / (2 * around));
    slot->mesh = test::sweep_tube_mesh(slot->model.branches[0], around, length / rings);
    slot->mask = segmentation::rasterize(slot->model, segmentation::grid_for(slot->model, 0.5, 2.0));
  }
  return *slot;
}

void BM_CpuCollisionQuery(benchmark::State& state) {
  const Vessel& v = vessel(static_cast<int>(state.range(0)));
  auto det = make_collision_detector(CollisionBackend::Cpu, v.mesh);
  // Wire-like segments inside the lumen, some touching the wall.
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> ang(0.1, kPi - 0.1), off(-2.2, 2.2), dir(-0.3, 0.3);
  std::vector<SegmentVolume> segs;
  int hits = 0;
  for (int i = 0; i < 4096; ++i) {
    const double a = ang(rng);
    const Vector3d c(v.bend_radius * std::cos(a) + off(rng), v.bend_radius * std::sin(a) + off(rng), off(rng));
    const Vector3d t = (Vector3d(-std::sin(a), std::cos(a), 0) + Vector3d(dir(rng), dir(rng), dir(rng))).normalized();
    segs.push_back({c, c + 1.5 * t, 0.45});
    hits += det->collides(segs.back());
  }
  std::size_t i = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(det->collides(segs[i++ & 4095]));
  }
  state.counters["triangles"] = static_cast<double>(v.mesh.faces.size());
  state.counters["hit_fraction"] = hits / 4096.0;
}
BENCHMARK(BM_CpuCollisionQuery)->Arg(10000)->Arg(100000)->Arg(1000000)->Unit(benchmark::kMicrosecond);

WireProperties bench_wire(int segments) {
  WireProperties p;
  p.segment_count = segments;
  p.segment_length_mm = 1.0;
  p.radius_mm = 0.45;
  p.theta_max_rad = 0.5;
  return p;
}

void BM_Cancellation(benchmark::State& state) {
  const Vessel& v = vessel(static_cast<int>(state.range(0)));
  Navigator nav(v.mesh, v.mask);
  // A straight wire entering the bend tangentially: its distal segments run into the outer wall.
  const double a0 = 0.05;
  const Vector3d p0(v.bend_radius * std::cos(a0), v.bend_radius * std::sin(a0), 0), d0(-std::sin(a0), std::cos(a0), 0);
  std::vector<Guidewire> wires;
  std::vector<int> segs;
  for (double depth = 12; depth <= 20; depth += 0.25) {
    Guidewire w = make_guidewire(bench_wire(40), p0, d0, depth);
    const auto hits = nav.colliding_segments(w);
    if (hits.empty() || hits.front() < first_free_joint(w)) continue;
    wires.push_back(w);
    segs.push_back(hits.front());
  }
  if (wires.empty()) {
    state.SkipWithError("no colliding configuration");
    return;
  }
  std::size_t i = 0, ok = 0, n = 0;
  Guidewire w = wires[0];
  for (auto _ : state) {
    const std::size_t k = i++ % wires.size();
    w = wires[k];
    ok += nav.cancel_collision(w, segs[k]).cancelled;
    ++n;
  }
  state.counters["triangles"] = static_cast<double>(v.mesh.faces.size());
  state.counters["cancelled_fraction"] = static_cast<double>(ok) / static_cast<double>(n);
}
BENCHMARK(BM_Cancellation)->Arg(10000)->Arg(100000)->Unit(benchmark::kMicrosecond);

// One full push (or pull) sub-step of 0.5 mm with every segment in the vessel.
void BM_PushStep(benchmark::State& state) {
  const int segments = static_cast<int>(state.range(0));
  const Vessel& v = vessel(100000, 40.0);
  Navigator nav(v.mesh, v.mask);
  const double a0 = 0.05;
  const Vector3d p0(40 * std::cos(a0), 40 * std::sin(a0), 0), d0(-std::sin(a0), std::cos(a0), 0);
  Guidewire w = make_guidewire(bench_wire(segments), p0, d0, 2.0);
  nav.push(w, segments * 1.0 - 4.0);  // navigate in first: the wire now follows the bend
  if (w.insertion_depth_mm < segments - 5.0) {
    state.SkipWithError("setup push was blocked");
    return;
  }
  bool forward = true;
  long collisions = 0, ap = 0;
  for (auto _ : state) {
    const StepStats s = forward ? nav.push(w, 0.5) : nav.pull(w, 0.5);
    collisions += s.collisions;
    ap += s.ap_events;
    forward = !forward;
  }
  state.SetItemsProcessed(state.iterations());
  state.counters["collisions_per_step"] = static_cast<double>(collisions) / static_cast<double>(state.iterations());
  state.counters["ap_per_step"] = static_cast<double>(ap) / static_cast<double>(state.iterations());
  state.counters["segments_inside"] = segments - first_free_joint(w);
}
BENCHMARK(BM_PushStep)->Arg(50)->Arg(100)->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
