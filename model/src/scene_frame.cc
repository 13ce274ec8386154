#include "equidiff/scene_frame.h"

#include <cmath>

#include "equidiff/track_heading.h"

namespace equidiff {
namespace {

// Local coordinates are rounded to this grid (0.1 mm, below NGSIM's 1/1000 ft): the same traffic
// given in two frames differs by ~1e-9 m after the change of frame, and the grid makes both give
// the network the same floats (a difference would otherwise flip a bf16 rounding now and then).
constexpr double kGridMetres = 1e-4;

double OnGrid(double v) { return std::round(v / kGridMetres) * kGridMetres; }

}  // namespace

// The direction a whole track moved in (first point to last), if it moved kStillMetres.
std::optional<Point> WholeTrackHeading(const std::vector<Point>& h) {
  return DisplacementHeading(h, static_cast<int>(h.size()) - 1, kStillMetres);
}

SceneFrame SceneFrame::Of(const Scene& scene) {
  SceneFrame f;
  const std::vector<Point>& h = scene.target;
  const int n = static_cast<int>(h.size());
  if (n == 0) return f;
  f.origin = h.back();
  // As TargetNoiseFrame (RecentHeading), then over its whole history.
  std::optional<Point> u = RecentHeading(h);
  if (!u) u = WholeTrackHeading(h);
  if (u) {
    f.cos = u->x;
    f.sin = u->y;
    return f;
  }
  // A target that has not moved: the direction the nearest neighbour that moved travelled in
  // (on a road, the traffic's), else the direction to the nearest neighbour. Only a lone target
  // that never moved is left in the caller's axes.
  const std::vector<Point>* nearest = nullptr;
  double nearest_d = 0;
  Point nearest_heading{};
  for (const auto& nb : scene.neighbours) {
    if (nb.empty()) continue;
    const double d = std::hypot(nb.back().x - f.origin.x, nb.back().y - f.origin.y);
    if (nearest && d >= nearest_d) continue;
    if (const std::optional<Point> v = WholeTrackHeading(nb)) {
      nearest = &nb;
      nearest_d = d;
      nearest_heading = *v;
    }
  }
  if (nearest) {
    f.cos = nearest_heading.x;
    f.sin = nearest_heading.y;
    return f;
  }
  for (const auto& nb : scene.neighbours) {
    if (nb.empty()) continue;
    const double dx = nb.back().x - f.origin.x, dy = nb.back().y - f.origin.y, d = std::hypot(dx, dy);
    if (d >= kStillMetres && (!nearest || d < nearest_d)) {
      nearest = &nb;
      nearest_d = d;
      f.cos = dx / d;
      f.sin = dy / d;
    }
  }
  return f;
}

Point SceneFrame::ToLocal(Point p) const {
  const double dx = p.x - origin.x, dy = p.y - origin.y;
  return {OnGrid(cos * dx + sin * dy), OnGrid(-sin * dx + cos * dy)};
}

Point SceneFrame::ToWorld(Point p) const { return {origin.x + cos * p.x - sin * p.y, origin.y + sin * p.x + cos * p.y}; }

std::vector<Point> SceneFrame::ToLocal(const std::vector<Point>& world) const {
  std::vector<Point> out;
  out.reserve(world.size());
  for (const Point& p : world) out.push_back(ToLocal(p));
  return out;
}

Scene SceneFrame::ToLocal(const Scene& world) const {
  Scene s;
  s.target = ToLocal(world.target);
  for (const auto& n : world.neighbours) s.neighbours.push_back(ToLocal(n));
  return s;
}

}  // namespace equidiff
