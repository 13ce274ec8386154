#include "equidiff/noise_frame.h"

#include <cmath>

namespace equidiff {
namespace {

constexpr int kOneSecond = 5;  // points at 5 Hz

}  // namespace

Eigen::Matrix2f TargetNoiseFrame(const std::vector<Point>& h) {
  const int n = static_cast<int>(h.size());
  for (int back : {kOneSecond, 1}) {
    if (n <= back) continue;
    const double dx = h[n - 1].x - h[n - 1 - back].x, dy = h[n - 1].y - h[n - 1 - back].y;
    const double len = std::hypot(dx, dy);
    if (len < kStillMetres) continue;
    const float ax = static_cast<float>(dx / len), ay = static_cast<float>(dy / len);
    Eigen::Matrix2f r;
    r << ax, ay, -ay, ax;
    return r;
  }
  return Eigen::Matrix2f::Identity();
}

}  // namespace equidiff
