#include "equidiff/stats.h"

#include "equidiff/track_heading.h"

#include <algorithm>
#include <cmath>

namespace equidiff {
double PredictiveEllipseScale2(size_t n, double coverage) {
  if (n < 3) return -2 * std::log(1 - coverage);  // chi-square, 2 dof
  const double nn = static_cast<double>(n), m = nn - 2;
  // F(2, m): P(F <= x) = 1 - (1 + 2 x / m)^(-m / 2), inverted.
  const double f = m / 2 * (std::pow(1 - coverage, -2 / m) - 1);
  return 2 * (nn - 1) * (nn + 1) / (nn * (nn - 2)) * f;
}

double PredictivePercentile(std::vector<double>& d, double q) {
  if (d.empty()) return 0;
  std::sort(d.begin(), d.end());
  const size_t n = d.size();
  const double pos = std::clamp(q * (n + 1) - 1, 0.0, static_cast<double>(n - 1));  // 0-based rank
  const size_t lo = static_cast<size_t>(std::floor(pos));
  const size_t hi = std::min(lo + 1, n - 1);
  const double v = d[lo] + (pos - lo) * (d[hi] - d[lo]);
  return n > 1 ? v * std::sqrt((n + 1.0) / (n - 1.0)) : v;
}

double Percentile(std::vector<double>& v, double q) {
  // Linear interpolation between order statistics (numpy's default).
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const double pos = q * (v.size() - 1);
  const size_t lo = static_cast<size_t>(std::floor(pos));
  const size_t hi = std::min(lo + 1, v.size() - 1);
  return v[lo] + (pos - lo) * (v[hi] - v[lo]);
}

Point HeadingOf(const std::vector<Point>& h) {
  // The calibration's heading (TravelHeading), so that along and across mean the same in the
  // reply's spreads as in the calibration that scaled them; the x axis for a target that never
  // moved (as ComputeStepStats takes a zero heading).
  return TravelHeading(h).value_or(Point{1, 0});
}

std::vector<StepStats> ComputeStepStats(const std::vector<std::vector<Point>>& samples, Point heading, double dt) {
  std::vector<StepStats> out;
  if (samples.empty()) return out;
  const size_t n = samples.size(), steps = samples[0].size();
  double hn = std::hypot(heading.x, heading.y);
  const Point along = hn > 1e-9 ? Point{heading.x / hn, heading.y / hn} : Point{1, 0};
  const Point cross = {-along.y, along.x};
  std::vector<double> dist(n);
  const double k2 = PredictiveEllipseScale2(n);
  for (size_t t = 0; t < steps; ++t) {
    StepStats s;
    s.t = dt * (t + 1);
    for (const auto& smp : samples) {
      s.mean.x += smp[t].x;
      s.mean.y += smp[t].y;
    }
    s.mean.x /= n;
    s.mean.y /= n;
    for (size_t i = 0; i < n; ++i) {
      const double dx = samples[i][t].x - s.mean.x, dy = samples[i][t].y - s.mean.y;
      s.cov_xx += dx * dx;
      s.cov_xy += dx * dy;
      s.cov_yy += dy * dy;
      dist[i] = std::hypot(dx, dy);
    }
    if (n > 1) {
      s.cov_xx /= n - 1;
      s.cov_xy /= n - 1;
      s.cov_yy /= n - 1;
    }
    // Eigen-decomposition of the symmetric 2x2 covariance in closed form.
    const double tr = s.cov_xx + s.cov_yy, det = s.cov_xx * s.cov_yy - s.cov_xy * s.cov_xy;
    const double disc = std::sqrt(std::max(0.0, tr * tr / 4 - det));
    const double l1 = std::max(0.0, tr / 2 + disc), l2 = std::max(0.0, tr / 2 - disc);
    s.semi_major = std::sqrt(k2 * l1);
    s.semi_minor = std::sqrt(k2 * l2);
    s.angle = 0.5 * std::atan2(2 * s.cov_xy, s.cov_xx - s.cov_yy);
    auto var_along = [&](Point u) { return u.x * u.x * s.cov_xx + 2 * u.x * u.y * s.cov_xy + u.y * u.y * s.cov_yy; };
    s.along_std = std::sqrt(std::max(0.0, var_along(along)));
    s.cross_std = std::sqrt(std::max(0.0, var_along(cross)));
    s.p50 = PredictivePercentile(dist, 0.50);
    s.p90 = PredictivePercentile(dist, 0.90);
    s.p99 = PredictivePercentile(dist, 0.99);
    out.push_back(s);
  }
  return out;
}

}  // namespace equidiff
