#include "equidiff/track_heading.h"

#include <cmath>

namespace equidiff {

std::optional<Point> DisplacementHeading(const std::vector<Point>& track, int back, double min_metres) {
  const int n = static_cast<int>(track.size());
  if (back < 1 || n <= back) return std::nullopt;
  const double dx = track[n - 1].x - track[n - 1 - back].x, dy = track[n - 1].y - track[n - 1 - back].y;
  const double len = std::hypot(dx, dy);
  if (len < min_metres || len == 0) return std::nullopt;
  return Point{dx / len, dy / len};
}

std::optional<Point> RecentHeading(const std::vector<Point>& track) {
  for (int back : {kPointsPerSecond, 1})
    if (auto u = DisplacementHeading(track, back, kStillMetres)) return u;
  return std::nullopt;
}

std::optional<Point> TravelHeading(const std::vector<Point>& track) {
  constexpr double kMoved = 1e-9;
  if (auto u = DisplacementHeading(track, kPointsPerSecond, kCalibrationMovingMetres)) return u;
  if (auto u = DisplacementHeading(track, 1, kMoved)) return u;
  return DisplacementHeading(track, static_cast<int>(track.size()) - 1, kMoved);
}

}  // namespace equidiff
