// Guidewire selection on the paper phantom (segmentation::paper_phantom: a trunk with a
// stenosis forking into a wide main branch and a narrow side branch leaving at about 50 deg).
#include <gwsim/selection/select.h>
#include <gwsim/segmentation/phantom.h>

#include <gtest/gtest.h>

#include "test_support.h"
#include "tube_mesh.h"

#include <cstdio>
#include <fstream>
#include <sstream>

using namespace gwsim;
using namespace gwsim::selection;

namespace {

std::string source_file(const std::string& relative) {
  std::ifstream in(std::string(GWSIM_SOURCE_DIR) + "/" + relative);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

const SelectionCase& phantom_case() {
  static const SelectionCase c = [] {
    SelectionCase s;
    const auto model = segmentation::paper_phantom();
    s.name = "phantom";
    s.description = "paper_phantom (analytic)";
    s.wall = test::sdf_tube_mesh(model, 0.35);
    s.lumen = segmentation::rasterize(model, segmentation::grid_for(model, 0.3, 2.0));
    s.centerline = model.centerline();
    s.entry_node = nearest_end_node(s.centerline, model.branches.front().axis_mm.front());
    s.target.kind = Target::Kind::BranchName;
    s.target.branch_name = "side";
    return s;
  }();
  return c;
}

Sweep phantom_sweep(const std::vector<std::string>& wires) {
  Sweep sweep;
  sweep.cases.push_back(phantom_case());
  const WireCatalogue all = parse_catalogue(source_file("data/wires.json"), "data/wires.json");
  sweep.catalogue = all;
  sweep.catalogue.wires.clear();
  for (const auto& name : wires)
    for (const auto& w : all.wires)
      if (w.name == name) sweep.catalogue.wires.push_back(w);
  EXPECT_EQ(sweep.catalogue.wires.size(), wires.size());
  return sweep;
}

const WireRecord* find(const std::vector<WireRecord>& records, const std::string& wire) {
  for (const auto& r : records)
    if (r.wire == wire) return &r;
  return nullptr;
}

TEST(Select, ExploreCatalogueOnPhantom) {
  Sweep sweep = phantom_sweep({"014-floppy-angled", "035-floppy-angled", "035-standard-angled", "035-super-stiff-straight"});
  const auto records = run_jobs(sweep, sweep_jobs(sweep), 2);
  for (const auto& r : records)
    std::printf("%-26s theta %.1f reached %d blocked %d depth %.1f/%.1f prog %.1f dev %.2f/%.2f E %.3g->%.3g "
                "contacts %d ap %d t %.2f s : %s\n",
                r.wire.c_str(), r.theta_max_deg, r.reached, r.blocked, r.reached_depth_mm, r.goal_depth_mm,
                r.route_progress_mm, r.mean_deviation_mm, r.max_deviation_mm, r.bending_before_nmm, r.bending_after_nmm,
                r.wall_contacts, r.ap_events, r.run_time_s, r.outcome.c_str());
}

}  // namespace
