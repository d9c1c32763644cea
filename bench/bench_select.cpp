// Guidewire selection throughput: wire runs (insert along the route with twists at the forks,
// then relax) per second on one thread and on two, for the shipped catalogue on
// ../shared/data/steve-arch (descending aorta -> LCCA and RCCA, the curves attached to the
// automatic centerline) and on the generated paper phantom (trunk -> side branch).
// Writes JSON to stdout (or --out FILE):
//   build/bench/bench_select [--out bench_select.json] [--cases steve,phantom]
#include <gwsim/core/error.h>
#include <gwsim/core/file_util.h>
#include <gwsim/geometry/centerline_extraction.h>
#include <gwsim/geometry/centerline_io.h>
#include <gwsim/geometry/mesh_io.h>
#include <gwsim/geometry/mesh_mask.h>
#include <gwsim/segmentation/phantom.h>
#include <gwsim/selection/select.h>

#include <nlohmann/json.hpp>

#include "../tests/support/tube_mesh.h"

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <string>
#include <thread>

using namespace gwsim;
using nlohmann::ordered_json;
namespace fs = std::filesystem;

namespace {

using Clock = std::chrono::steady_clock;

std::vector<Eigen::Vector3d> polyline(const Centerline& c) {
  std::vector<Eigen::Vector3d> p;
  for (int n : c.branches.at(0).nodes) p.push_back(c.nodes[n].position_mm);
  return p;
}

std::vector<selection::SelectionCase> steve_cases(const fs::path& data) {
  const fs::path dir = data / "steve-arch";
  if (!fs::exists(dir / "vessel_architecture_collision.obj")) return {};
  selection::SelectionCase base;
  base.wall = geometry::read_mesh(dir / "vessel_architecture_collision.obj");
  base.lumen = geometry::mask_from_closed_mesh(base.wall, 0.5);
  base.centerline = geometry::centerline_from_surface(base.wall);
  // The descending aorta's end: the end node farthest along the body axis (x) from the head.
  const Centerline lcca = geometry::read_centerline(dir / "centerlines" / "Centerline curve - LCCA.mrk.json");
  const double head_x = lcca.nodes[lcca.branches[0].nodes.back()].position_mm.x();
  double best = -1;
  for (int e : base.centerline.end_nodes()) {
    const double d = std::abs(base.centerline.nodes[e].position_mm.x() - head_x);
    if (d > best) best = d, base.entry_node = e;
  }
  const relax::MeshWallDistance wall(base.wall, relax::MeshSign::FaceNormals);
  std::vector<selection::SelectionCase> cases;
  for (const char* name : {"LCCA", "RCCA"}) {
    selection::SelectionCase c = base;
    c.name = std::string("steve-") + name;
    c.description = "steve-arch -> " + std::string(name);
    const Centerline curve = geometry::read_centerline(dir / "centerlines" / (std::string("Centerline curve - ") + name + ".mrk.json"));
    c.centerline = selection::attach_curve(base.centerline, polyline(curve), name,
                                           [&](const Eigen::Vector3d& p) { return -wall.signed_distance_mm(p); });
    c.target.kind = selection::Target::Kind::BranchName;
    c.target.branch_name = name;
    cases.push_back(std::move(c));
  }
  return cases;
}

selection::SelectionCase phantom_case() {
  const auto model = segmentation::paper_phantom();
  selection::SelectionCase c;
  c.name = "phantom-side";
  c.description = "paper_phantom -> side";
  c.wall = test::sdf_tube_mesh(model, 0.35);
  c.lumen = segmentation::rasterize(model, segmentation::grid_for(model, 0.3, 2.0));
  c.centerline = model.centerline();
  c.entry_node = selection::nearest_end_node(c.centerline, model.branches.front().axis_mm.front());
  c.target.kind = selection::Target::Kind::BranchName;
  c.target.branch_name = "side";
  return c;
}

ordered_json measure(const std::string& name, std::vector<selection::SelectionCase> cases, const selection::WireCatalogue& cat) {
  selection::Sweep sweep;
  sweep.cases = std::move(cases);
  sweep.catalogue = cat;
  const auto jobs = selection::sweep_jobs(sweep);
  ordered_json j;
  j["case"] = name;
  j["wire_runs"] = jobs.size();
  std::string reference;
  for (int threads : {1, 2}) {
    const auto t0 = Clock::now();
    auto records = selection::run_jobs(sweep, jobs, threads);
    const double s = std::chrono::duration<double>(Clock::now() - t0).count();
    int reached = 0;
    for (auto& r : records) {
      reached += r.reached ? 1 : 0;
      r.run_time_s = 0;
    }
    const std::string text = selection::results_to_json({"", {0, 1}, static_cast<int>(jobs.size()), records});
    if (reference.empty()) reference = text;
    j["threads_" + std::to_string(threads)] = {{"seconds", s}, {"wire_runs_per_s", jobs.size() / s}, {"reached", reached},
                                               {"identical_to_1_thread", text == reference}};
    std::fprintf(stderr, "bench_select: %s, %d thread(s): %zu runs in %.2f s = %.2f runs/s (%d reached)\n", name.c_str(),
                 threads, jobs.size(), s, jobs.size() / s, reached);
  }
  j["speedup_2_over_1"] = j["threads_1"]["seconds"].get<double>() / j["threads_2"]["seconds"].get<double>();
  return j;
}

}  // namespace

int main(int argc, char** argv) {
  std::string out, only = "steve,phantom";
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--out" && i + 1 < argc) out = argv[++i];
    else if (a == "--cases" && i + 1 < argc) only = argv[++i];
    else {
      std::fprintf(stderr, "usage: bench_select [--out FILE] [--cases steve,phantom]\n");
      return 2;
    }
  }
  const fs::path catalogue_path = fs::path(GWSIM_SOURCE_DIR) / "data" / "wires.json";
  const auto catalogue = selection::read_catalogue(catalogue_path);
  const char* env = std::getenv("GWSIM_SHARED_DATA");
  const fs::path data = env ? fs::path(env) : fs::path(GWSIM_SHARED_DATA_DIR);
  ordered_json j;
  j["bench"] = "bench_select";
  j["catalogue"] = catalogue_path.string();
  j["wires"] = catalogue.wires.size();
  j["hardware_threads"] = std::thread::hardware_concurrency();
  j["results"] = ordered_json::array();
  if (only.find("steve") != std::string::npos) {
    auto cases = steve_cases(data);
    if (cases.empty()) j["skipped"] = "steve-arch: " + (data / "steve-arch").string() + " is absent";
    else j["results"].push_back(measure("steve-arch (descending aorta -> LCCA, RCCA)", std::move(cases), catalogue));
  }
  if (only.find("phantom") != std::string::npos) j["results"].push_back(measure("paper phantom -> side branch", {phantom_case()}, catalogue));
  const std::string text = j.dump(2);
  if (out.empty()) std::cout << text << '\n';
  else write_file_atomically(out, [&](std::ostream& os) { os << text << '\n'; });
  return 0;
}
