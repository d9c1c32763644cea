// Centerline I/O: VTK PolyData lines (VMTK), gwsim JSON, 3D Slicer markup curves.
#include "gwsim/geometry/centerline_io.h"

#include "gwsim/core/file_util.h"
#include "vtp.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <ostream>
#include <unordered_map>
#include <unordered_set>

namespace gwsim::geometry {

using io_detail::fail;
namespace fs = std::filesystem;

const char* to_string(CenterlineFormat format) {
  switch (format) {
    case CenterlineFormat::VTP: return "vtp";
    case CenterlineFormat::Json: return "json";
    case CenterlineFormat::SlicerMarkups: return "mrk.json";
    case CenterlineFormat::Auto: break;
  }
  return "auto";
}

CenterlineFormat centerline_format_from_path(const fs::path& path) {
  const std::string ext = lower_extension(path);
  if (ext == ".mrk.json") return CenterlineFormat::SlicerMarkups;
  if (ext == ".json") return CenterlineFormat::Json;
  if (ext == ".vtp") return CenterlineFormat::VTP;
  throw InvalidInputError(path.string(), "unknown centerline format '" + ext +
                                             "' (expected .vtp, .json or .mrk.json)");
}

namespace {

void validate(const Centerline& c, const std::string& source) {
  for (std::size_t i = 0; i < c.nodes.size(); ++i) {
    const auto& n = c.nodes[i];
    if (!n.position_mm.allFinite() || !std::isfinite(n.radius_mm))
      throw InvalidInputError(source, "centerline node " + std::to_string(i) + " has a non-finite position or radius");
  }
  for (std::size_t b = 0; b < c.branches.size(); ++b) {
    const auto& br = c.branches[b];
    if (br.nodes.size() < 2)
      throw InvalidInputError(source, "centerline branch " + std::to_string(b) + " has fewer than 2 nodes");
    for (const int n : br.nodes)
      if (n < 0 || static_cast<std::size_t>(n) >= c.nodes.size())
        throw InvalidInputError(source, "centerline branch " + std::to_string(b) + " references node " +
                                            std::to_string(n) + " of " + std::to_string(c.nodes.size()) +
                                            " (index out of range)");
  }
}

// ---------------------------------------------------------------- VTP lines -> graph

struct CellKey {
  double x, y, z;
  bool operator==(const CellKey& o) const { return x == o.x && y == o.y && z == o.z; }
};
struct CellKeyHash {
  std::size_t operator()(const CellKey& k) const {
    const std::hash<double> h;
    return h(k.x) * 73856093u ^ h(k.y) * 19349663u ^ h(k.z) * 83492791u;
  }
};

/// Maps point ids to graph nodes: the same id, or a position within the tolerance of an
/// earlier node's, gives the same node.
class NodeMerger {
 public:
  NodeMerger(const std::vector<Eigen::Vector3d>& points, double tol) : points_(points), tol_(tol), node_of_(points.size(), -1) {}
  int node(std::int64_t id) {
    int& n = node_of_[static_cast<std::size_t>(id)];
    if (n >= 0) return n;
    const Eigen::Vector3d& p = points_[static_cast<std::size_t>(id)];
    if (tol_ > 0) {
      const CellKey k = key(p);
      for (int dx = -1; dx <= 1; ++dx)
        for (int dy = -1; dy <= 1; ++dy)
          for (int dz = -1; dz <= 1; ++dz) {
            const auto it = grid_.find({k.x + dx, k.y + dy, k.z + dz});
            if (it == grid_.end()) continue;
            for (const int cand : it->second)
              if ((positions[cand] - p).norm() <= tol_) return n = cand;
          }
      n = static_cast<int>(positions.size());
      grid_[k].push_back(n);
    } else {
      const auto [it, inserted] = exact_.try_emplace({p.x(), p.y(), p.z()}, static_cast<int>(positions.size()));
      if (!inserted) return n = it->second;
      n = it->second;
    }
    positions.push_back(p);
    first_id.push_back(id);
    return n;
  }
  std::vector<Eigen::Vector3d> positions;
  std::vector<std::int64_t> first_id;  ///< the point id that created each node

 private:
  CellKey key(const Eigen::Vector3d& p) const {
    return {std::floor(p.x() / tol_), std::floor(p.y() / tol_), std::floor(p.z() / tol_)};
  }
  const std::vector<Eigen::Vector3d>& points_;
  double tol_;
  std::vector<int> node_of_;
  std::unordered_map<CellKey, std::vector<int>, CellKeyHash> grid_;
  std::unordered_map<CellKey, int, CellKeyHash> exact_;
};

std::uint64_t edge_key(int a, int b) {
  const auto lo = static_cast<std::uint32_t>(std::min(a, b)), hi = static_cast<std::uint32_t>(std::max(a, b));
  return (std::uint64_t{lo} << 32) | hi;
}

Centerline centerline_from_vtp(const fs::path& path, const std::vector<std::uint8_t>& bytes,
                               const CenterlineReadOptions& options) {
  const io_detail::VtpPolyData pd = io_detail::read_vtp(path, bytes, true);
  if (pd.lines.size() == 0) fail(path, "no line cells: not a centerline");
  const std::vector<double>* radius = nullptr;
  for (const auto& a : pd.point_data)
    if (a.name == options.radius_array && a.components == 1) radius = &a.values;

  NodeMerger merger(pd.points, options.merge_tolerance_mm);
  std::vector<std::vector<int>> sequences;
  for (std::size_t c = 0; c < pd.lines.size(); ++c) {
    std::vector<int> seq;
    for (std::size_t k = pd.lines.begin(c); k < pd.lines.end(c); ++k) {
      const int n = merger.node(pd.lines.connectivity[k]);
      if (seq.empty() || seq.back() != n) seq.push_back(n);
    }
    if (seq.size() >= 2) sequences.push_back(std::move(seq));
  }
  if (sequences.empty()) fail(path, "every line cell has fewer than two distinct points");

  const std::size_t nn = merger.positions.size();
  std::vector<std::vector<int>> neighbours(nn);
  std::unordered_set<std::uint64_t> edges;
  for (const auto& seq : sequences)
    for (std::size_t i = 0; i + 1 < seq.size(); ++i)
      if (edges.insert(edge_key(seq[i], seq[i + 1])).second) {
        neighbours[seq[i]].push_back(seq[i + 1]);
        neighbours[seq[i + 1]].push_back(seq[i]);
      }
  auto junction = [&](int n) { return neighbours[n].size() != 2; };

  // Branches: maximal paths between junctions (degree != 2), directed as first traversed.
  std::unordered_set<std::uint64_t> used;
  auto other = [&](int n, int prev) { return neighbours[n][0] == prev ? neighbours[n][1] : neighbours[n][0]; };
  std::vector<std::vector<int>> paths;
  for (const auto& seq : sequences)
    for (std::size_t i = 0; i + 1 < seq.size(); ++i) {
      if (!used.insert(edge_key(seq[i], seq[i + 1])).second) continue;
      std::vector<int> fwd{seq[i], seq[i + 1]};
      for (int prev = seq[i], cur = seq[i + 1]; !junction(cur);) {
        const int next = other(cur, prev);
        if (!used.insert(edge_key(cur, next)).second) break;  // closed loop
        fwd.push_back(next);
        prev = cur;
        cur = next;
      }
      std::vector<int> back;
      for (int prev = seq[i + 1], cur = seq[i]; !junction(cur);) {
        const int next = other(cur, prev);
        if (!used.insert(edge_key(cur, next)).second) break;
        back.push_back(next);
        prev = cur;
        cur = next;
      }
      std::reverse(back.begin(), back.end());
      back.insert(back.end(), fwd.begin(), fwd.end());
      paths.push_back(std::move(back));
    }

  Centerline out;
  out.nodes.resize(nn);
  for (std::size_t n = 0; n < nn; ++n) {
    out.nodes[n].position_mm = to_lps(options.file_frame, merger.positions[n]);
    out.nodes[n].radius_mm = radius ? (*radius)[static_cast<std::size_t>(merger.first_id[n])] : 0.0;
  }
  for (auto& p : paths) out.branches.push_back({std::move(p), ""});
  return out;
}

// ---------------------------------------------------------------- JSON

nlohmann::json parse_json(const fs::path& path, const std::vector<std::uint8_t>& bytes) {
  try {
    return nlohmann::json::parse(bytes.begin(), bytes.end());
  } catch (const nlohmann::json::exception& e) {
    fail(path, std::string("bad JSON: ") + e.what());
  }
}

Eigen::Vector3d json_point(const fs::path& path, const nlohmann::json& j, const std::string& what) {
  if (!j.is_array() || j.size() != 3) fail(path, what + " must be an array of 3 numbers");
  Eigen::Vector3d p;
  for (int c = 0; c < 3; ++c) {
    if (!j[c].is_number()) fail(path, what + " must be an array of 3 numbers");
    p[c] = j[c].get<double>();
  }
  if (!p.allFinite()) fail(path, what + " is not finite");
  return p;
}

Centerline centerline_from_json(const fs::path& path, const std::vector<std::uint8_t>& bytes,
                                const CenterlineReadOptions& options) {
  const nlohmann::json j = parse_json(path, bytes);
  try {
    if (!j.is_object()) fail(path, "expected a JSON object");
    if (j.contains("format") && j["format"] != "gwsim-centerline")
      fail(path, "JSON 'format' is " + j["format"].dump() + ", expected \"gwsim-centerline\"");
    if (j.contains("units") && j["units"] != "mm") fail(path, "JSON 'units' must be \"mm\"");
    const Frame frame = j.contains("frame") ? parse_frame(j["frame"].get<std::string>(), path.string() + ": frame")
                                            : options.file_frame;
    if (!j.contains("nodes") || !j["nodes"].is_array()) fail(path, "missing 'nodes' array");
    if (!j.contains("branches") || !j["branches"].is_array()) fail(path, "missing 'branches' array");
    Centerline c;
    const auto& nodes = j["nodes"];
    c.nodes.resize(nodes.size());
    for (std::size_t i = 0; i < nodes.size(); ++i) {
      const std::string what = "nodes[" + std::to_string(i) + "]";
      if (!nodes[i].is_object() || !nodes[i].contains("position_mm")) fail(path, what + " lacks position_mm");
      c.nodes[i].position_mm = to_lps(frame, json_point(path, nodes[i]["position_mm"], what + ".position_mm"));
      c.nodes[i].radius_mm = nodes[i].value("radius_mm", 0.0);
    }
    const auto& branches = j["branches"];
    for (std::size_t b = 0; b < branches.size(); ++b) {
      const std::string what = "branches[" + std::to_string(b) + "]";
      if (!branches[b].is_object() || !branches[b].contains("nodes") || !branches[b]["nodes"].is_array())
        fail(path, what + " lacks a 'nodes' array");
      CenterlineBranch br;
      for (const auto& n : branches[b]["nodes"]) {
        if (!n.is_number_integer()) fail(path, what + ".nodes holds a non-integer");
        const auto v = n.get<std::int64_t>();
        if (v < 0 || static_cast<std::uint64_t>(v) >= c.nodes.size())
          fail(path, what + " references node " + std::to_string(v) + " of " + std::to_string(c.nodes.size()) +
                         " (index out of range)");
        br.nodes.push_back(static_cast<int>(v));
      }
      br.name = branches[b].value("name", std::string());
      c.branches.push_back(std::move(br));
    }
    validate(c, path.string());
    return c;
  } catch (const nlohmann::json::exception& e) {
    fail(path, std::string("unexpected JSON content: ") + e.what());
  }
}

std::string markup_name_from_file(const fs::path& path) {
  std::string name = path.filename().string();
  const std::string ext = ".mrk.json";
  if (name.size() > ext.size()) name.resize(name.size() - ext.size());
  const auto dash = name.rfind(" - ");
  if (dash != std::string::npos && dash + 3 < name.size()) name = name.substr(dash + 3);
  return name;
}

Centerline centerline_from_markups(const fs::path& path, const std::vector<std::uint8_t>& bytes,
                                   const CenterlineReadOptions& options) {
  const nlohmann::json j = parse_json(path, bytes);
  try {
    if (!j.is_object() || !j.contains("markups") || !j["markups"].is_array() || j["markups"].empty())
      fail(path, "not a Slicer markups file (no 'markups' array)");
    Centerline c;
    const auto& markups = j["markups"];
    for (std::size_t m = 0; m < markups.size(); ++m) {
      const auto& mk = markups[m];
      const std::string what = "markups[" + std::to_string(m) + "]";
      if (!mk.is_object() || !mk.contains("controlPoints") || !mk["controlPoints"].is_array())
        fail(path, what + " has no controlPoints array");
      const Frame frame = mk.contains("coordinateSystem")
                              ? parse_frame(mk["coordinateSystem"].get<std::string>(),
                                            path.string() + ": " + what + ".coordinateSystem")
                              : options.file_frame;
      const auto& cps = mk["controlPoints"];
      if (cps.size() < 2) continue;  // a single point is not a curve
      const nlohmann::json* radius = nullptr;
      if (mk.contains("measurements") && mk["measurements"].is_array())
        for (const auto& meas : mk["measurements"])
          if (meas.is_object() && meas.value("name", std::string()) == "Radius" && meas.contains("controlPointValues") &&
              meas["controlPointValues"].is_array() && meas["controlPointValues"].size() == cps.size())
            radius = &meas["controlPointValues"];
      CenterlineBranch br;
      for (std::size_t i = 0; i < cps.size(); ++i) {
        const std::string pw = what + ".controlPoints[" + std::to_string(i) + "].position";
        if (!cps[i].is_object() || !cps[i].contains("position")) fail(path, pw + " is missing");
        CenterlineNode node;
        node.position_mm = to_lps(frame, json_point(path, cps[i]["position"], pw));
        if (radius && (*radius)[i].is_number()) node.radius_mm = (*radius)[i].get<double>();
        br.nodes.push_back(static_cast<int>(c.nodes.size()));
        c.nodes.push_back(node);
      }
      br.name = mk.contains("name") && mk["name"].is_string() ? mk["name"].get<std::string>()
                                                              : markup_name_from_file(path);
      if (markups.size() > 1 && !mk.contains("name")) br.name += "-" + std::to_string(m);
      c.branches.push_back(std::move(br));
    }
    if (c.branches.empty()) fail(path, "no markup curve with at least two control points");
    validate(c, path.string());
    return c;
  } catch (const nlohmann::json::exception& e) {
    fail(path, std::string("unexpected JSON content: ") + e.what());
  }
}

}  // namespace

Centerline read_centerline(const fs::path& path, const CenterlineReadOptions& options) {
  const CenterlineFormat format =
      options.format == CenterlineFormat::Auto ? centerline_format_from_path(path) : options.format;
  const std::vector<std::uint8_t> bytes = read_file_bytes(path, options.max_file_bytes);
  switch (format) {
    case CenterlineFormat::VTP: return centerline_from_vtp(path, bytes, options);
    case CenterlineFormat::Json: return centerline_from_json(path, bytes, options);
    case CenterlineFormat::SlicerMarkups: return centerline_from_markups(path, bytes, options);
    case CenterlineFormat::Auto: break;
  }
  fail(path, "unknown centerline format");
}

void write_centerline(const fs::path& path, const Centerline& centerline, const CenterlineWriteOptions& options) {
  const CenterlineFormat format =
      options.format == CenterlineFormat::Auto ? centerline_format_from_path(path) : options.format;
  validate(centerline, path.string());
  std::vector<Eigen::Vector3d> positions;
  std::vector<double> radii;
  for (const auto& n : centerline.nodes) {
    positions.push_back(from_lps(options.file_frame, n.position_mm));
    radii.push_back(n.radius_mm);
  }
  if (format == CenterlineFormat::VTP) {
    io_detail::VtpCells cells;
    io_detail::VtpWriteInput in;
    in.points = &positions;
    in.cells = &cells;
    in.cells_are_lines = true;
    in.point_data.push_back({"MaximumInscribedSphereRadius", &radii});
    std::vector<std::int32_t> ids;
    for (std::size_t b = 0; b < centerline.branches.size(); ++b) {
      for (const int n : centerline.branches[b].nodes) cells.connectivity.push_back(n);
      cells.offsets.push_back(static_cast<std::int64_t>(cells.connectivity.size()));
      ids.push_back(static_cast<std::int32_t>(b));
    }
    in.cell_data.push_back({"BranchId", ids});
    in.cell_data.push_back({"CenterlineIds", ids});
    write_file_atomically(path, [&](std::ostream& out) {
      io_detail::write_vtp(out, in, options.encoding, false, true);
    });
    return;
  }
  if (format != CenterlineFormat::Json)
    throw InvalidInputError(path.string(), std::string("cannot write centerlines as ") + to_string(format) +
                                               " (use .vtp or .json)");
  nlohmann::json j;
  j["format"] = "gwsim-centerline";
  j["version"] = 1;
  j["frame"] = to_string(options.file_frame);
  j["units"] = "mm";
  nlohmann::json nodes = nlohmann::json::array();
  for (std::size_t i = 0; i < positions.size(); ++i)
    nodes.push_back({{"position_mm", {positions[i].x(), positions[i].y(), positions[i].z()}}, {"radius_mm", radii[i]}});
  j["nodes"] = std::move(nodes);
  nlohmann::json branches = nlohmann::json::array();
  for (const auto& b : centerline.branches) branches.push_back({{"name", b.name}, {"nodes", b.nodes}});
  j["branches"] = std::move(branches);
  j["end_nodes"] = centerline.end_nodes();
  j["bifurcation_nodes"] = centerline.bifurcation_nodes();
  const std::string text = j.dump(1);
  write_file_atomically(path, [&](std::ostream& out) { out << text << '\n'; });
}

}  // namespace gwsim::geometry
