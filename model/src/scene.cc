#include "equidiff/scene.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include "absl/strings/str_cat.h"

namespace equidiff {
namespace {

absl::Status CheckFinite(const std::vector<Point>& pts, const std::string& field) {
  for (size_t i = 0; i < pts.size(); ++i)
    if (!std::isfinite(pts[i].x) || !std::isfinite(pts[i].y))
      return absl::InvalidArgumentError(absl::StrCat(field, "[", i, "] is not finite"));
  return absl::OkStatus();
}

}  // namespace

absl::Status ValidateScene(const Scene& scene, const ModelConfig& cfg) {
  if (static_cast<int>(scene.target.size()) != cfg.history_len)
    return absl::InvalidArgumentError(absl::StrCat("target history has ", scene.target.size(),
                                                   " points, expected ", cfg.history_len));
  if (auto s = CheckFinite(scene.target, "target history"); !s.ok()) return s;
  if (static_cast<int>(scene.neighbours.size()) > cfg.max_neighbours)
    return absl::InvalidArgumentError(absl::StrCat("scene has ", scene.neighbours.size(),
                                                   " neighbours, at most ", cfg.max_neighbours, " allowed"));
  for (size_t j = 0; j < scene.neighbours.size(); ++j) {
    const auto& n = scene.neighbours[j];
    if (n.size() < 2 || static_cast<int>(n.size()) > cfg.history_len)
      return absl::InvalidArgumentError(absl::StrCat("neighbours[", j, "] history has ", n.size(),
                                                     " points, expected 2 to ", cfg.history_len));
    if (auto s = CheckFinite(n, absl::StrCat("neighbours[", j, "] history")); !s.ok()) return s;
  }
  return absl::OkStatus();
}

namespace {
constexpr double kNeighbourGridMetres = 1e-4;
}  // namespace

std::vector<int> SelectNeighbourIndices(const std::vector<Point>& target,
                                        const std::vector<std::vector<Point>>& candidates,
                                        const ModelConfig& cfg) {
  const Point now = target.back();
  std::vector<std::pair<double, int>> near;
  for (size_t i = 0; i < candidates.size(); ++i) {
    if (candidates[i].empty()) continue;
    const Point p = candidates[i].back();
    // On a 0.1 mm grid, as the compute frame's coordinates (scene_frame.h): the same traffic in
    // another frame differs by ~1e-9 m, which must not reorder near-equal distances.
    const double d = std::round(std::hypot(p.x - now.x, p.y - now.y) / kNeighbourGridMetres) * kNeighbourGridMetres;
    if (d <= cfg.neighbour_radius) near.emplace_back(d, static_cast<int>(i));
  }
  std::stable_sort(near.begin(), near.end(),
                   [](const auto& a, const auto& b) { return a.first < b.first; });
  if (static_cast<int>(near.size()) > cfg.max_neighbours) near.resize(cfg.max_neighbours);
  std::vector<int> out;
  for (const auto& [_, i] : near) out.push_back(i);
  return out;
}

std::vector<std::vector<Point>> SelectNeighbours(const std::vector<Point>& target,
                                                 const std::vector<std::vector<Point>>& candidates,
                                                 const ModelConfig& cfg) {
  std::vector<std::vector<Point>> out;
  for (int i : SelectNeighbourIndices(target, candidates, cfg)) out.push_back(candidates[i]);
  return out;
}

}  // namespace equidiff
