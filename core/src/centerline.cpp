#include "gwsim/core/centerline.h"

#include "gwsim/core/error.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace gwsim {

std::vector<int> Centerline::node_degrees() const {
  std::vector<int> degree(nodes.size(), 0);
  for (const auto& b : branches)
    for (std::size_t i = 0; i + 1 < b.nodes.size(); ++i) {
      ++degree[b.nodes[i]];
      ++degree[b.nodes[i + 1]];
    }
  return degree;
}

std::vector<int> Centerline::end_nodes() const {
  std::vector<int> out;
  const auto degree = node_degrees();
  for (std::size_t i = 0; i < degree.size(); ++i)
    if (degree[i] == 1) out.push_back(static_cast<int>(i));
  return out;
}

std::vector<int> Centerline::bifurcation_nodes() const {
  std::vector<int> out;
  const auto degree = node_degrees();
  for (std::size_t i = 0; i < degree.size(); ++i)
    if (degree[i] >= 3) out.push_back(static_cast<int>(i));
  return out;
}

double Centerline::branch_length_mm(std::size_t branch) const {
  const auto& b = branches.at(branch);
  double length = 0.0;
  for (std::size_t i = 0; i + 1 < b.nodes.size(); ++i)
    length += (nodes[b.nodes[i + 1]].position_mm - nodes[b.nodes[i]].position_mm).norm();
  return length;
}

double Centerline::total_length_mm() const {
  double length = 0.0;
  for (std::size_t b = 0; b < branches.size(); ++b) length += branch_length_mm(b);
  return length;
}

CenterlinePoint nearest_point(const Centerline& centerline, const Eigen::Vector3d& p_mm) {
  CenterlinePoint best;
  best.distance_mm = std::numeric_limits<double>::infinity();
  for (std::size_t bi = 0; bi < centerline.branches.size(); ++bi) {
    const auto& b = centerline.branches[bi];
    double arclength = 0.0;
    for (std::size_t s = 0; s + 1 < b.nodes.size(); ++s) {
      const auto& n0 = centerline.nodes[b.nodes[s]];
      const auto& n1 = centerline.nodes[b.nodes[s + 1]];
      const Eigen::Vector3d d = n1.position_mm - n0.position_mm;
      const double len2 = d.squaredNorm();
      const double t = len2 > 0 ? std::clamp((p_mm - n0.position_mm).dot(d) / len2, 0.0, 1.0) : 0.0;
      const Eigen::Vector3d q = n0.position_mm + t * d;
      const double dist = (p_mm - q).norm();
      if (dist < best.distance_mm) {
        best.branch = static_cast<int>(bi);
        best.segment = static_cast<int>(s);
        best.t = t;
        best.position_mm = q;
        best.radius_mm = (1 - t) * n0.radius_mm + t * n1.radius_mm;
        best.distance_mm = dist;
        best.arclength_mm = arclength + t * std::sqrt(len2);
      }
      arclength += std::sqrt(len2);
    }
  }
  if (best.branch < 0) best.distance_mm = 0.0;
  return best;
}

Centerline resample(const Centerline& centerline, double step_mm) {
  if (!(step_mm > 0.0) || !std::isfinite(step_mm))
    throw InvalidInputError("step_mm", "resampling step must be a positive number of millimetres");
  Centerline out;
  std::vector<int> remap(centerline.nodes.size(), -1);  // graph nodes keep their identity
  auto graph_node = [&](int old_index) {
    if (remap[old_index] < 0) {
      remap[old_index] = static_cast<int>(out.nodes.size());
      out.nodes.push_back(centerline.nodes[old_index]);
    }
    return remap[old_index];
  };
  for (const auto& b : centerline.branches) {
    if (b.nodes.size() < 2) continue;
    CenterlineBranch nb;
    nb.name = b.name;
    nb.nodes.push_back(graph_node(b.nodes.front()));
    // Cumulative arclength along the branch.
    std::vector<double> s(b.nodes.size(), 0.0);
    for (std::size_t i = 1; i < b.nodes.size(); ++i)
      s[i] = s[i - 1] + (centerline.nodes[b.nodes[i]].position_mm - centerline.nodes[b.nodes[i - 1]].position_mm).norm();
    const double length = s.back();
    const int pieces = std::max(1, static_cast<int>(std::lround(length / step_mm)));
    std::size_t seg = 0;
    for (int k = 1; k < pieces; ++k) {
      const double target = length * k / pieces;
      while (seg + 2 < s.size() && s[seg + 1] < target) ++seg;
      const double span = s[seg + 1] - s[seg];
      const double t = span > 0 ? (target - s[seg]) / span : 0.0;
      const auto& n0 = centerline.nodes[b.nodes[seg]];
      const auto& n1 = centerline.nodes[b.nodes[seg + 1]];
      CenterlineNode n;
      n.position_mm = (1 - t) * n0.position_mm + t * n1.position_mm;
      n.radius_mm = (1 - t) * n0.radius_mm + t * n1.radius_mm;
      nb.nodes.push_back(static_cast<int>(out.nodes.size()));
      out.nodes.push_back(n);
    }
    nb.nodes.push_back(graph_node(b.nodes.back()));
    out.branches.push_back(std::move(nb));
  }
  return out;
}

CurveDistance distance_to(const Centerline& from, const Centerline& to) {
  CurveDistance result;
  if (from.nodes.empty()) return result;
  std::vector<double> d;
  d.reserve(from.nodes.size());
  for (const auto& n : from.nodes) d.push_back(nearest_point(to, n.position_mm).distance_mm);
  double sum = 0.0;
  for (double x : d) {
    sum += x;
    result.max_mm = std::max(result.max_mm, x);
  }
  result.mean_mm = sum / static_cast<double>(d.size());
  std::nth_element(d.begin(), d.begin() + static_cast<long>(d.size() / 2), d.end());
  result.median_mm = d[d.size() / 2];
  return result;
}

}  // namespace gwsim
