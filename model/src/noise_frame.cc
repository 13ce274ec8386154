#include "equidiff/noise_frame.h"

#include "equidiff/track_heading.h"

namespace equidiff {

Eigen::Matrix2f TargetNoiseFrame(const std::vector<Point>& h) {
  const std::optional<Point> u = RecentHeading(h);
  if (!u) return Eigen::Matrix2f::Identity();
  const float ax = static_cast<float>(u->x), ay = static_cast<float>(u->y);
  Eigen::Matrix2f r;
  r << ax, ay, -ay, ax;
  return r;
}

}  // namespace equidiff
