// GL collision query time per segment vs mesh size (paper section 1.3: < 1 ms per query on an
// 11,172-triangle patient mesh; our goal <= 0.2 ms). Single queries, batched queries, the plain
// (non-conservative) rasterisation, the unculled whole-mesh draw of the paper's scheme, and the
// exact CPU backend for comparison.
//
//   build-gl/bench/bench_gl_collision --benchmark_counters_tabular=true
//
// Meshes: a tube bent along a quarter circle (bend radius 40 mm, lumen 4 mm), tessellated to
// ~11k, ~100k and ~1M triangles. Segments: wire-like (length 1 mm, radius 0.45 mm) around the
// lumen, a third nearly parallel to the wall, about half touching it.
#include "../navigation/src/gl_collision.h"

#include <gwsim/render/gl_context.h>

#include <benchmark/benchmark.h>

#include <cmath>
#include <cstdlib>
#include <iostream>
#include <map>
#include <memory>
#include <random>

namespace {

using gwsim::navigation::SegmentVolume;
constexpr double kPi = 3.14159265358979323846;
constexpr double kBend = 40.0, kLumen = 4.0, kArc = kPi / 2;

gwsim::TriangleMesh bent_tube(int sides, int rings) {
  gwsim::TriangleMesh m;
  for (int i = 0; i <= rings; ++i) {
    const double s = kArc * i / rings;
    for (int k = 0; k < sides; ++k) {
      const double phi = 2 * kPi * k / sides;
      const double rr = kBend + kLumen * std::cos(phi);
      m.vertices.emplace_back(rr * std::cos(s), rr * std::sin(s), kLumen * std::sin(phi));
    }
  }
  for (int i = 0; i < rings; ++i) {
    for (int k = 0; k < sides; ++k) {
      const int a = i * sides + k, b = i * sides + (k + 1) % sides;
      m.faces.push_back({a, b, a + sides});
      m.faces.push_back({b, b + sides, a + sides});
    }
  }
  return m;
}

// Meshes by nominal triangle count: 2 * sides * rings.
const gwsim::TriangleMesh& mesh_of(int64_t triangles) {
  static std::map<int64_t, gwsim::TriangleMesh> cache;
  auto it = cache.find(triangles);
  if (it != cache.end()) return it->second;
  int sides = 48, rings = 116;  // 11,136: the paper's patient mesh had 11,172
  if (triangles == 100000) sides = 128, rings = 390;
  if (triangles == 1000000) sides = 400, rings = 1250;
  return cache.emplace(triangles, bent_tube(sides, rings)).first->second;
}

std::vector<SegmentVolume> wire_segments(int count) {
  std::mt19937 rng(42);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  std::normal_distribution<double> gauss;
  std::vector<SegmentVolume> out;
  for (int i = 0; i < count; ++i) {
    const double s = kArc * (0.05 + 0.9 * u01(rng));
    const Eigen::Vector3d centre(kBend * std::cos(s), kBend * std::sin(s), 0);
    const Eigen::Vector3d tangent(-std::sin(s), std::cos(s), 0);
    Eigen::Vector3d off(gauss(rng), gauss(rng), gauss(rng));
    off -= off.dot(tangent) * tangent;
    off.normalize();
    SegmentVolume seg;
    seg.start_mm = centre + kLumen * (0.3 + 0.75 * u01(rng)) * off;
    Eigen::Vector3d dir(gauss(rng), gauss(rng), gauss(rng));
    if (i % 3 == 0) dir = tangent + 0.15 * dir;
    seg.end_mm = seg.start_mm + dir.normalized() * 1.0;
    seg.radius_mm = 0.45;
    out.push_back(seg);
  }
  return out;
}

const std::vector<SegmentVolume>& segments() {
  static const auto s = wire_segments(4096);
  return s;
}

std::unique_ptr<gwsim::navigation::CollisionDetector> make(benchmark::State& state, int64_t triangles, bool conservative,
                                                           bool culling) {
  std::string why;
  if (!gwsim::render::gl_available(&why)) {
    state.SkipWithError(("no GL context: " + why).c_str());
    return nullptr;
  }
  gwsim::navigation::GlCollisionOptions options;
  options.conservative = conservative;
  gwsim::navigation::GlCollisionTuning tuning;
  tuning.cpu_cluster_culling = culling;
  if (const char* c = std::getenv("GWSIM_BENCH_CLUSTER")) tuning.cluster_triangles = std::atoi(c);
  auto detector = gwsim::navigation::make_gl_collision_detector(mesh_of(triangles), options, tuning);
  static bool printed = false;
  if (!printed) {
    const auto info = gwsim::navigation::gl_collision_info(*detector);
    std::cerr << "GL: " << info->renderer << " | " << info->version << " | EGL " << info->platform << "\n";
    printed = true;
  }
  // llvmpipe compiles shader variants at the first draw: keep that out of the timings.
  std::vector<std::uint8_t> warm;
  detector->collides(std::span<const SegmentVolume>(segments().data(), 64), warm);
  return detector;
}

void report(benchmark::State& state, const gwsim::navigation::CollisionDetector& detector, std::size_t queried,
            std::size_t hits) {
  const auto info = gwsim::navigation::gl_collision_info(detector);
  state.counters["s_per_seg"] =
      benchmark::Counter(static_cast<double>(queried), benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
  state.counters["tris_per_seg"] = static_cast<double>(info->stats.triangles_drawn) / std::max<double>(1, info->stats.segments);
  state.counters["draws_per_seg"] = static_cast<double>(info->stats.draws) / std::max<double>(1, info->stats.segments);
  state.counters["hit_frac"] = static_cast<double>(hits) / std::max<double>(1, queried);
  state.counters["triangles"] = static_cast<double>(info->triangles);
  state.SetItemsProcessed(static_cast<int64_t>(queried));
}

void BM_GlSingle(benchmark::State& state, bool conservative, bool culling) {
  auto detector = make(state, state.range(0), conservative, culling);
  if (!detector) return;
  const auto& segs = segments();
  std::size_t i = 0, hits = 0;
  for (auto _ : state) {
    hits += detector->collides(segs[i % segs.size()]) ? 1 : 0;
    ++i;
  }
  report(state, *detector, i, hits);
}

void BM_GlBatched(benchmark::State& state, bool conservative, bool culling) {
  auto detector = make(state, state.range(0), conservative, culling);
  if (!detector) return;
  const std::size_t batch = static_cast<std::size_t>(state.range(1));
  const auto& segs = segments();
  std::vector<std::uint8_t> out;
  std::size_t offset = 0, queried = 0, hits = 0;
  for (auto _ : state) {
    if (offset + batch > segs.size()) offset = 0;
    detector->collides(std::span<const SegmentVolume>(segs.data() + offset, batch), out);
    offset += batch;
    queried += batch;
    for (auto h : out) hits += h;
  }
  report(state, *detector, queried, hits);
}

void BM_CpuSingle(benchmark::State& state) {
  auto detector = gwsim::navigation::make_collision_detector(gwsim::navigation::CollisionBackend::Cpu, mesh_of(state.range(0)));
  const auto& segs = segments();
  std::size_t i = 0, hits = 0;
  for (auto _ : state) {
    hits += detector->collides(segs[i % segs.size()]) ? 1 : 0;
    ++i;
  }
  state.counters["s_per_seg"] =
      benchmark::Counter(static_cast<double>(i), benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
  state.counters["hit_frac"] = static_cast<double>(hits) / std::max<double>(1, i);
}

}  // namespace

BENCHMARK_CAPTURE(BM_GlSingle, conservative, true, true)->Arg(11136)->Arg(100000)->Arg(1000000)->Unit(benchmark::kMicrosecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_GlBatched, conservative, true, true)
    ->Args({11136, 256})->Args({100000, 256})->Args({1000000, 256})->Args({11136, 1024})->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_GlSingle, plain, false, true)->Arg(11136)->Unit(benchmark::kMicrosecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_GlBatched, plain, false, true)->Args({11136, 256})->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_GlSingle, unculled_conservative, true, false)->Arg(11136)->Arg(100000)->Unit(benchmark::kMicrosecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_GlBatched, unculled_conservative, true, false)->Args({11136, 256})->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_GlBatched, unculled_plain, false, false)->Args({11136, 256})->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_CpuSingle)->Arg(11136)->Arg(100000)->Arg(1000000)->Unit(benchmark::kMicrosecond)->UseRealTime();

BENCHMARK_MAIN();
