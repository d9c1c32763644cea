// Pipeline benchmark: each stage (read, segment, surface, centerline) on the vmtk aorta and on a
// generated 512x512x400 CT phantom; wall time per stage and peak memory per case. Each case runs
// in its own child process so its peak resident memory is its own.
//
//   build/bench/bench_pipeline [--case vmtk|large|all] [--out bench-pipeline.json]
//
// Goals (issue 2): whole pipeline on vmtk aorta <= 10 s; large phantom <= 60 s and <= 4 GiB.

#include <gwsim/geometry/centerline_extraction.h>
#include <gwsim/geometry/surface.h>
#include <gwsim/segmentation/image_io.h>
#include <gwsim/segmentation/phantom.h>
#include <gwsim/segmentation/segment.h>

#include <nlohmann/json.hpp>

#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <string>

namespace {

using nlohmann::ordered_json;
using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

double peak_rss_mib() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return static_cast<double>(usage.ru_maxrss) / 1024.0;
}

ordered_json run_stages(const std::function<gwsim::ImageVolume()>& load, const gwsim::segmentation::SegmentationOptions& seg) {
  ordered_json j;
  auto t0 = Clock::now();
  const gwsim::ImageVolume image = load();
  j["read_s"] = seconds_since(t0);
  j["dims"] = {image.dims[0], image.dims[1], image.dims[2]};
  t0 = Clock::now();
  const auto segmented = gwsim::segmentation::segment_lumen(image, seg);
  j["segment_s"] = seconds_since(t0);
  j["mask_voxels"] = segmented.voxels;
  t0 = Clock::now();
  gwsim::geometry::SurfaceReport sr;
  gwsim::geometry::SurfaceOptions so;  // as `gwsim pipeline` meshes by default
  so.target_edge_mm = gwsim::geometry::edge_for_spacing_mm(segmented.mask.spacing_mm);
  const auto surface = gwsim::geometry::surface_from_mask(segmented.mask, so, &sr);
  j["surface_s"] = seconds_since(t0);
  j["triangles"] = surface.faces.size();
  t0 = Clock::now();
  const auto centerline = gwsim::geometry::centerline_from_surface(surface);
  j["centerline_s"] = seconds_since(t0);
  j["branches"] = centerline.branches.size();
  j["total_s"] = j["read_s"].get<double>() + j["segment_s"].get<double>() + j["surface_s"].get<double>() +
                 j["centerline_s"].get<double>();
  j["peak_memory_mib"] = peak_rss_mib();
  return j;
}

ordered_json vmtk_case() {
  const std::filesystem::path file = std::filesystem::path(GWSIM_SHARED_DATA_DIR) / "vmtk-aorta" / "aorta.mha";
  if (!std::filesystem::exists(file)) return {{"skipped", "shared data absent: " + file.string()}};
  return run_stages([&] { return gwsim::segmentation::read_volume(file); }, {});
}

ordered_json large_case() {
  auto t0 = Clock::now();
  const auto model = gwsim::segmentation::paper_phantom();
  gwsim::Volume<float> grid;
  grid.dims = {512, 512, 400};
  Eigen::Vector3d lo, hi;
  model.bounds(lo, hi);
  const double spacing = std::max({(hi - lo).x() / 500.0, (hi - lo).y() / 500.0, (hi - lo).z() / 390.0});
  grid.spacing_mm = Eigen::Vector3d::Constant(spacing);
  grid.origin_mm = 0.5 * (lo + hi) - 0.5 * spacing * Eigen::Vector3d(511, 511, 399);
  gwsim::ImageVolume ct = gwsim::segmentation::synthesize_ct(model, grid);
  const double generate_s = seconds_since(t0);
  auto j = run_stages([&] { return std::move(ct); }, {});
  j["generate_s"] = generate_s;
  j["spacing_mm"] = spacing;
  return j;
}

/// Runs `fn` in a child process and returns its JSON (so peak memory is per case).
ordered_json in_child(const std::function<ordered_json()>& fn) {
  const std::string tmp = "/tmp/gwsim-bench-" + std::to_string(::getpid()) + ".json";
  const pid_t pid = fork();
  if (pid == 0) {
    ordered_json j;
    try {
      j = fn();
    } catch (const std::exception& e) {
      j = {{"error", e.what()}};
    }
    std::ofstream(tmp) << j.dump();
    std::_Exit(0);
  }
  int status = 0;
  waitpid(pid, &status, 0);
  std::ifstream in(tmp);
  ordered_json j = in ? ordered_json::parse(in, nullptr, false) : ordered_json{{"error", "child failed"}};
  std::filesystem::remove(tmp);
  return j;
}

}  // namespace

int main(int argc, char** argv) {
  std::string which = "all", out = "bench-pipeline.json";
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string a = argv[i];
    if (a == "--case") which = argv[i + 1];
    else if (a == "--out") out = argv[i + 1];
    else {
      std::fprintf(stderr, "usage: bench_pipeline [--case vmtk|large|all] [--out FILE]\n");
      return 2;
    }
  }
  ordered_json result;
  result["machine_cores"] = sysconf(_SC_NPROCESSORS_ONLN);
  if (which == "vmtk" || which == "all") result["vmtk_aorta"] = in_child(vmtk_case);
  if (which == "large" || which == "all") result["phantom_512x512x400"] = in_child(large_case);
  std::ofstream(out) << result.dump(2) << '\n';
  std::printf("%s\n", result.dump(2).c_str());
  return 0;
}
