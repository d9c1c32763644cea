// Centerline readers/writers: gwsim JSON and VTP round trips, VMTK-style overlapping lines
// merged into a graph, Slicer markups, bad input, and the real centerlines in ../shared/data.
#include "gwsim/geometry/centerline_io.h"

#include "gwsim/core/error.h"
#include "gwsim/core/file_util.h"
#include "test_support.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <set>

namespace gwsim::geometry {
namespace {

namespace fs = std::filesystem;

void write_text(const fs::path& p, const std::string& s) { std::ofstream(p, std::ios::binary) << s; }

// A Y: trunk 0..4 (bifurcation at node 4), left 4..8, right 4..11. Nodes are numbered in the
// order the branches first visit them, so a VTP round trip keeps every index.
Centerline y_centerline() {
  Centerline c;
  auto add = [&](double x, double y, double z, double r) {
    c.nodes.push_back({Eigen::Vector3d(x, y, z), r});
    return static_cast<int>(c.nodes.size() - 1);
  };
  CenterlineBranch trunk{{}, "trunk"}, left{{}, "left iliac"}, right{{}, "right iliac"};
  for (int i = 0; i <= 4; ++i) trunk.nodes.push_back(add(10.1 + 0.01 * i, -20.2, 100.0 - 10.3 * i, 9.5 - 0.3 * i));
  left.nodes.push_back(4);
  for (int i = 1; i <= 4; ++i) left.nodes.push_back(add(10.14 + 3.3 * i, -20.2 + 0.1 * i, 58.8 - 7.7 * i, 5.1 - 0.2 * i));
  right.nodes.push_back(4);
  for (int i = 1; i <= 3; ++i) right.nodes.push_back(add(10.14 - 3.1 * i, -20.2, 58.8 - 8.1 * i, 4.9 - 0.1 * i));
  c.branches = {trunk, left, right};
  return c;
}

void expect_same_graph(const Centerline& a, const Centerline& b, bool names) {
  ASSERT_EQ(a.nodes.size(), b.nodes.size());
  for (std::size_t i = 0; i < a.nodes.size(); ++i) {
    EXPECT_EQ(a.nodes[i].position_mm, b.nodes[i].position_mm) << i;
    EXPECT_EQ(a.nodes[i].radius_mm, b.nodes[i].radius_mm) << i;
  }
  ASSERT_EQ(a.branches.size(), b.branches.size());
  for (std::size_t i = 0; i < a.branches.size(); ++i) {
    EXPECT_EQ(a.branches[i].nodes, b.branches[i].nodes) << i;
    if (names) {
      EXPECT_EQ(a.branches[i].name, b.branches[i].name) << i;
    }
  }
}

void expect_rejected(const fs::path& p, const std::string& what = "") {
  gwsim::test::expect_invalid_input(p, [&] { read_centerline(p); }, what);
}

TEST(CenterlineIo, JsonRoundTripIsExactAndListsEndsAndBifurcations) {
  const Centerline c = y_centerline();
  const fs::path p = test::scratch_dir() / "y.json";
  write_centerline(p, c);
  expect_same_graph(read_centerline(p), c, true);
  const auto bytes = read_file_bytes(p);
  const auto j = nlohmann::json::parse(bytes.begin(), bytes.end());
  EXPECT_EQ(j["format"], "gwsim-centerline");
  EXPECT_EQ(j["frame"], "LPS");
  EXPECT_EQ(j["end_nodes"].get<std::vector<int>>(), (std::vector<int>{0, 8, 11}));
  EXPECT_EQ(j["bifurcation_nodes"].get<std::vector<int>>(), (std::vector<int>{4}));
  EXPECT_EQ(j["branches"][1]["name"], "left iliac");
}

TEST(CenterlineIo, RasOptionFlipsXAndYInTheFileOnly) {
  const Centerline c = y_centerline();
  const fs::path dir = test::scratch_dir();
  CenterlineWriteOptions wo;
  wo.file_frame = Frame::RAS;
  write_centerline(dir / "ras.json", c, wo);
  const auto bytes = read_file_bytes(dir / "ras.json");
  const auto j = nlohmann::json::parse(bytes.begin(), bytes.end());
  EXPECT_EQ(j["frame"], "RAS");
  EXPECT_EQ(j["nodes"][3]["position_mm"][0].get<double>(), -c.nodes[3].position_mm.x());
  EXPECT_EQ(j["nodes"][3]["position_mm"][1].get<double>(), -c.nodes[3].position_mm.y());
  EXPECT_EQ(j["nodes"][3]["position_mm"][2].get<double>(), c.nodes[3].position_mm.z());
  expect_same_graph(read_centerline(dir / "ras.json"), c, true);  // the file says RAS

  write_centerline(dir / "ras.vtp", c, {CenterlineFormat::Auto, Frame::RAS, FileEncoding::Binary});
  const Centerline literal = read_centerline(dir / "ras.vtp");  // VTP cannot say: taken as LPS
  EXPECT_EQ(literal.nodes[3].position_mm, Eigen::Vector3d(-c.nodes[3].position_mm.x(), -c.nodes[3].position_mm.y(),
                                                          c.nodes[3].position_mm.z()));
  CenterlineReadOptions ro;
  ro.file_frame = Frame::RAS;
  expect_same_graph(read_centerline(dir / "ras.vtp", ro), c, false);
}

TEST(CenterlineIo, VtpRoundTripKeepsGraphRadiiAndBranchOrder) {
  const Centerline c = y_centerline();
  for (const auto enc : {FileEncoding::Binary, FileEncoding::Ascii}) {
    const fs::path p = test::scratch_dir() / "y.vtp";
    write_centerline(p, c, {CenterlineFormat::Auto, Frame::LPS, enc});
    const Centerline back = read_centerline(p);
    expect_same_graph(back, c, false);
    EXPECT_EQ(back.bifurcation_nodes(), std::vector<int>{4});
    // VTK-side content: one line per branch, radius point array, branch cell array.
    const auto bytes = read_file_bytes(p);
    const std::string text(bytes.begin(), bytes.end());
    EXPECT_NE(text.find("NumberOfLines=\"3\""), std::string::npos);
    EXPECT_NE(text.find("Name=\"MaximumInscribedSphereRadius\""), std::string::npos);
    EXPECT_NE(text.find("Name=\"BranchId\""), std::string::npos);
    EXPECT_NE(text.find("Name=\"CenterlineIds\""), std::string::npos);
  }
}

// VMTK writes one line per source->target path, each with its own copy of the trunk points.
Centerline vmtk_style_lines(double jitter_mm) {
  const Centerline y = y_centerline();
  Centerline lines;
  for (int side : {1, 2}) {
    CenterlineBranch line;
    for (const auto* b : {&y.branches[0], &y.branches[side]})
      for (std::size_t k = (b == &y.branches[0] ? 0 : 1); k < b->nodes.size(); ++k) {
        CenterlineNode n = y.nodes[b->nodes[k]];
        if (side == 2) n.position_mm.x() += jitter_mm;
        line.nodes.push_back(static_cast<int>(lines.nodes.size()));
        lines.nodes.push_back(n);
      }
    // VMTK lines often repeat their last point.
    line.nodes.push_back(static_cast<int>(lines.nodes.size()));
    lines.nodes.push_back(lines.nodes.back());
    lines.branches.push_back(line);
  }
  return lines;
}

TEST(CenterlineIo, OverlappingVmtkLinesBecomeTrunkPlusBranchesAtABifurcation) {
  const fs::path p = test::scratch_dir() / "vmtk.vtp";
  const Centerline y = y_centerline();
  for (double jitter : {0.0, 4e-7}) {
    write_centerline(p, vmtk_style_lines(jitter), {});
    const Centerline g = read_centerline(p);
    ASSERT_EQ(g.branches.size(), 3u) << jitter;
    ASSERT_EQ(g.nodes.size(), y.nodes.size()) << jitter;
    for (std::size_t b = 0; b < 3; ++b) {
      ASSERT_EQ(g.branches[b].nodes.size(), y.branches[b].nodes.size()) << b;
      for (std::size_t k = 0; k < y.branches[b].nodes.size(); ++k)
        EXPECT_NEAR((g.nodes[g.branches[b].nodes[k]].position_mm - y.nodes[y.branches[b].nodes[k]].position_mm).norm(),
                    0.0, 1e-6);
    }
    EXPECT_EQ(g.bifurcation_nodes().size(), 1u);
    EXPECT_EQ(g.end_nodes().size(), 3u);
    EXPECT_NEAR(g.total_length_mm(), y.total_length_mm(), 1e-5);
  }
  // Lines that never come within the tolerance stay separate: two branches, no bifurcation.
  write_centerline(p, vmtk_style_lines(0.01), {});
  const Centerline apart = read_centerline(p);
  EXPECT_EQ(apart.branches.size(), 2u);
  EXPECT_TRUE(apart.bifurcation_nodes().empty());
}

TEST(CenterlineIo, SlicerMarkupCurveInRasWithRadiusAndName) {
  const fs::path dir = test::scratch_dir();
  write_text(dir / "Centerline curve - BA.mrk.json", R"({
    "markups": [{
      "type": "Curve", "coordinateSystem": "RAS",
      "controlPoints": [ {"position": [1.5, 2.0, 3.0]}, {"position": [4.0, -5.0, 6.25]}, {"position": [7, 8, 9]} ],
      "measurements": [ {"name": "length"}, {"name": "Radius", "controlPointValues": [2.0, 1.5, 1.25]} ]
    }]})");
  const Centerline c = read_centerline(dir / "Centerline curve - BA.mrk.json");
  ASSERT_EQ(c.branches.size(), 1u);
  EXPECT_EQ(c.branches[0].name, "BA");
  ASSERT_EQ(c.nodes.size(), 3u);
  EXPECT_EQ(c.nodes[1].position_mm, Eigen::Vector3d(-4.0, 5.0, 6.25));
  EXPECT_EQ(c.nodes[2].radius_mm, 1.25);

  write_text(dir / "named.mrk.json", R"({"markups": [{"name": "Basilar", "coordinateSystem": "LPS",
    "controlPoints": [ {"position": [1, 2, 3]}, {"position": [4, 5, 6]} ]}]})");
  const Centerline n = read_centerline(dir / "named.mrk.json");
  EXPECT_EQ(n.branches[0].name, "Basilar");
  EXPECT_EQ(n.nodes[0].position_mm, Eigen::Vector3d(1, 2, 3));
  EXPECT_EQ(n.nodes[0].radius_mm, 0.0);
}

TEST(CenterlineIo, RejectsBadInput) {
  const fs::path dir = test::scratch_dir();
  write_text(dir / "syntax.json", "{\"nodes\": [");
  expect_rejected(dir / "syntax.json", "JSON");
  write_text(dir / "range.json", R"({"nodes": [{"position_mm": [0,0,0]}, {"position_mm": [1,0,0]}],
                                     "branches": [{"nodes": [0, 2]}]})");
  expect_rejected(dir / "range.json", "out of range");
  write_text(dir / "short.json", R"({"nodes": [{"position_mm": [0,0,0]}], "branches": [{"nodes": [0]}]})");
  expect_rejected(dir / "short.json", "fewer than 2");
  write_text(dir / "nonodes.json", R"({"branches": []})");
  expect_rejected(dir / "nonodes.json", "nodes");
  write_text(dir / "pos.json", R"({"nodes": [{"position_mm": [0,0]}], "branches": []})");
  expect_rejected(dir / "pos.json", "position_mm");
  write_text(dir / "frame.json", R"({"frame": "XYZ", "nodes": [], "branches": []})");
  expect_rejected(dir / "frame.json", "frame");
  write_text(dir / "empty.mrk.json", R"({"markups": []})");
  expect_rejected(dir / "empty.mrk.json", "markups");
  write_text(dir / "types.mrk.json", R"({"markups": [{"controlPoints": [{"position": "here"}, {"position": [1,2,3]}]}]})");
  expect_rejected(dir / "types.mrk.json", "position");
  // A surface is not a centerline.
  const std::string surface =
      "<?xml version=\"1.0\"?><VTKFile type=\"PolyData\" version=\"1.0\"><PolyData><Piece NumberOfPoints=\"3\" "
      "NumberOfPolys=\"1\"><Points><DataArray type=\"Float32\" NumberOfComponents=\"3\" format=\"ascii\">0 0 0 1 0 0 0 1 0"
      "</DataArray></Points><Polys><DataArray type=\"Int32\" Name=\"connectivity\" format=\"ascii\">0 1 2</DataArray>"
      "<DataArray type=\"Int32\" Name=\"offsets\" format=\"ascii\">3</DataArray></Polys></Piece></PolyData></VTKFile>";
  write_text(dir / "surface.vtp", surface);
  expect_rejected(dir / "surface.vtp", "no line");
  write_text(dir / "cut.vtp", surface.substr(0, surface.size() / 2));
  expect_rejected(dir / "cut.vtp", "XML");
  write_text(dir / "c.txt", "");
  expect_rejected(dir / "c.txt", "unknown centerline format");
  Centerline bad = y_centerline();
  bad.branches[1].nodes.push_back(99);
  EXPECT_THROW(write_centerline(dir / "bad.json", bad), InvalidInputError);
  EXPECT_THROW(write_centerline(dir / "bad.mrk.json", y_centerline()), InvalidInputError);
}

// ------------------------------------------------------------------ real data

TEST(CenterlineIoRealData, VmtkAortaCenterlineIsATrunkAndTwoIliacs) {
  GWSIM_REQUIRE_SHARED(p, "vmtk-aorta/aorta-centerline.vtp");
  CenterlineReadOptions ro;
  ro.file_frame = Frame::RAS;  // README: the VMTK surface and centerlines are RAS
  const Centerline c = read_centerline(p, ro);
  double rmin = 1e9, rmax = -1e9;
  std::size_t samples = 0;
  for (const auto& b : c.branches) samples += b.nodes.size();
  for (const auto& n : c.nodes) {
    rmin = std::min(rmin, n.radius_mm);
    rmax = std::max(rmax, n.radius_mm);
  }
  std::printf("aorta-centerline.vtp: %zu nodes (file: 409 points), %zu branches (%zu/%zu/%zu nodes), ends=%zu "
              "bifurcations=%zu, radius %.4f..%.4f mm, length %.1f mm\n",
              c.nodes.size(), c.branches.size(), c.branches[0].nodes.size(),
              c.branches.size() > 1 ? c.branches[1].nodes.size() : 0,
              c.branches.size() > 2 ? c.branches[2].nodes.size() : 0, c.end_nodes().size(),
              c.bifurcation_nodes().size(), rmin, rmax, c.total_length_mm());
  EXPECT_EQ(c.branches.size(), 3u);
  EXPECT_EQ(c.end_nodes().size(), 3u);
  EXPECT_EQ(c.bifurcation_nodes().size(), 1u);
  EXPECT_LT(c.nodes.size(), 409u);        // the shared trunk is stored once
  EXPECT_GT(c.nodes.size(), 409u - 211u);
  EXPECT_NEAR(rmin, 2.7758680852, 1e-6);  // RangeMin / RangeMax in the file
  EXPECT_NEAR(rmax, 7.5780218521, 1e-6);
  // First point of both lines (the inlet), RAS (222.096, 175.870, 21.673) in the file.
  const auto& inlet = c.nodes[c.branches[0].nodes.front()].position_mm;
  EXPECT_NEAR(inlet.x(), -222.0963, 1e-3);
  EXPECT_NEAR(inlet.y(), -175.8700, 1e-3);
  EXPECT_NEAR(inlet.z(), 21.6731, 1e-3);
  // The trunk ends where the lines separate: both iliacs start there.
  EXPECT_EQ(c.branches[1].nodes.front(), c.branches[0].nodes.back());
  EXPECT_EQ(c.branches[2].nodes.front(), c.branches[0].nodes.back());
}

TEST(CenterlineIoRealData, VmtkBranchSplitCenterlineGivesTheSameGraph) {
  GWSIM_REQUIRE_SHARED(whole, "vmtk-aorta/aorta-centerline.vtp");
  GWSIM_REQUIRE_SHARED(split, "vmtk-aorta/aorta-centerline-branches.vtp");
  const Centerline a = read_centerline(whole);
  const Centerline b = read_centerline(split);
  std::printf("aorta-centerline-branches.vtp: %zu nodes, %zu branches, ends=%zu bifurcations=%zu, length %.1f mm "
              "(unsplit: %.1f mm)\n",
              b.nodes.size(), b.branches.size(), b.end_nodes().size(), b.bifurcation_nodes().size(),
              b.total_length_mm(), a.total_length_mm());
  EXPECT_EQ(b.branches.size(), 3u);
  EXPECT_EQ(b.bifurcation_nodes().size(), 1u);
  EXPECT_EQ(b.end_nodes().size(), 3u);
  EXPECT_NEAR(b.total_length_mm(), a.total_length_mm(), 0.01 * a.total_length_mm());
  const auto d = distance_to(b, a);
  EXPECT_LT(d.max_mm, 0.5);
}

TEST(CenterlineIoRealData, SteveArchSlicerCurvesAreNamedLpsBranches) {
  GWSIM_REQUIRE_SHARED(dir, "steve-arch/centerlines");
  std::set<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) {
    if (lower_extension(e.path()) != ".mrk.json") continue;
    const Centerline c = read_centerline(e.path());
    ASSERT_EQ(c.branches.size(), 1u) << e.path();
    names.insert(c.branches[0].name);
    const auto bytes = read_file_bytes(e.path());
    const auto j = nlohmann::json::parse(bytes.begin(), bytes.end());
    const auto& cps = j["markups"][0]["controlPoints"];
    ASSERT_EQ(c.nodes.size(), cps.size());
    const auto first = cps[0]["position"].get<std::vector<double>>();
    EXPECT_EQ(c.nodes[0].position_mm, Eigen::Vector3d(first[0], first[1], first[2]));  // file is LPS
    double rmin = 1e9;
    for (const auto& n : c.nodes) rmin = std::min(rmin, n.radius_mm);
    std::printf("%s: branch '%s', %zu nodes, %.1f mm, min radius %.2f mm\n", e.path().filename().c_str(),
                c.branches[0].name.c_str(), c.nodes.size(), c.total_length_mm(), rmin);
    EXPECT_GT(rmin, 0.0);  // the Radius measurement is read
  }
  EXPECT_EQ(names, (std::set<std::string>{"LCCA", "LVA", "RCCA", "RVA"}));
}

}  // namespace
}  // namespace gwsim::geometry
