#include "equidiff/eval/metrics.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace equidiff::eval {

void PointMetrics::Add(const std::vector<Point>& p, const std::vector<Point>& y) {
  for (size_t h = 0; h < kHorizonSteps.size(); ++h) {
    const int t = kHorizonSteps[h];
    const double dx = p[t].x - y[t].x, dy = p[t].y - y[t].y;
    sq[h] += dx * dx + dy * dy;
    l2[h] += std::sqrt(dx * dx + dy * dy);
  }
  ++n;
}

nlohmann::json PointMetrics::ToJson() const {
  nlohmann::json j;
  for (size_t h = 0; h < 5; ++h) {
    j["rmse"].push_back(n ? std::sqrt(sq[h] / n) : 0.0);
    j["mean_l2"].push_back(n ? l2[h] / n : 0.0);
  }
  return j;
}

namespace {

// log(mean(exp(e))) without overflow: the log density of an equal-weight kernel mixture.
double LogMeanExp(const std::vector<double>& e) {
  double best = -std::numeric_limits<double>::infinity();
  for (double v : e) best = std::max(best, v);
  double s = 0;
  for (double v : e) s += std::exp(v - best);
  return best + std::log(s / e.size());
}

}  // namespace

double KdeNll(const std::vector<Point>& pts, Point y) {
  const size_t n = pts.size();
  double mx = 0, my = 0;
  for (Point p : pts) mx += p.x, my += p.y;
  mx /= n;
  my /= n;
  double cxx = 0, cxy = 0, cyy = 0;
  for (Point p : pts) {
    cxx += (p.x - mx) * (p.x - mx);
    cxy += (p.x - mx) * (p.y - my);
    cyy += (p.y - my) * (p.y - my);
  }
  const double denom = n > 1 ? n - 1 : 1;
  const double f2 = std::pow(static_cast<double>(n), -2.0 / 6.0);  // Scott factor^2 in 2-D
  cxx = cxx / denom * f2 + 1e-4;
  cyy = cyy / denom * f2 + 1e-4;
  cxy = cxy / denom * f2;
  const double det = cxx * cyy - cxy * cxy;
  const double ixx = cyy / det, iyy = cxx / det, ixy = -cxy / det;
  std::vector<double> e(n);
  for (size_t i = 0; i < n; ++i) {
    const double dx = y.x - pts[i].x, dy = y.y - pts[i].y;
    e[i] = -0.5 * (dx * dx * ixx + 2 * dx * dy * ixy + dy * dy * iyy);
  }
  return -(LogMeanExp(e) - std::log(2 * M_PI) - 0.5 * std::log(det));
}

double KdeNll1d(const std::vector<double>& v, double y) {
  const size_t n = v.size();
  double mean = 0;
  for (double x : v) mean += x;
  mean /= n;
  double var = 0;
  for (double x : v) var += (x - mean) * (x - mean);
  const double f2 = std::pow(static_cast<double>(n), -2.0 / 5.0);  // Scott factor^2 in 1-D
  const double bw2 = var / (n > 1 ? n - 1 : 1) * f2 + 1e-4;
  std::vector<double> e(n);
  for (size_t i = 0; i < n; ++i) e[i] = -0.5 * (y - v[i]) * (y - v[i]) / bw2;
  return -(LogMeanExp(e) - 0.5 * std::log(2 * M_PI * bw2));
}

void SampleMetrics::Add(const std::vector<std::vector<Point>>& samples, const std::vector<Point>& y) {
  one_sample.Add(samples[0], y);
  const size_t tf = y.size();
  std::vector<Point> mean(tf);
  for (const auto& s : samples)
    for (size_t t = 0; t < tf; ++t) mean[t].x += s[t].x / samples.size(), mean[t].y += s[t].y / samples.size();
  mean_of_samples.Add(mean, y);
  double best_ade = std::numeric_limits<double>::infinity(), best_fde = best_ade;
  for (const auto& s : samples) {
    double ade = 0;
    for (size_t t = 0; t < tf; ++t) ade += std::hypot(s[t].x - y[t].x, s[t].y - y[t].y);
    best_ade = std::min(best_ade, ade / tf);
    best_fde = std::min(best_fde, std::hypot(s[tf - 1].x - y[tf - 1].x, s[tf - 1].y - y[tf - 1].y));
  }
  ade_sum += best_ade;
  fde_sum += best_fde;
  misses += best_fde > miss_threshold;
  for (size_t h = 0; h < kHorizonSteps.size(); ++h) {
    std::vector<Point> at;
    for (const auto& s : samples) at.push_back(s[kHorizonSteps[h]]);
    nll[h] += KdeNll(at, y[kHorizonSteps[h]]);
  }
  ++n;
}

nlohmann::json SampleMetrics::ToJson() const {
  nlohmann::json j;
  j["one_sample"] = one_sample.ToJson();
  j["mean_of_samples"] = mean_of_samples.ToJson();
  j["min_ade"] = n ? ade_sum / n : 0.0;
  j["min_fde"] = n ? fde_sum / n : 0.0;
  j["miss_rate"] = n ? static_cast<double>(misses) / n : 0.0;
  for (double v : nll) j["nll"].push_back(n ? v / n : 0.0);
  j["samples"] = n;
  return j;
}

std::vector<Point> ConstantVelocity(const std::vector<Point>& h, int window, int future_len) {
  const size_t last = h.size() - 1;
  const double vx = (h[last].x - h[last - window].x) / window, vy = (h[last].y - h[last - window].y) / window;
  std::vector<Point> out(future_len);
  for (int t = 0; t < future_len; ++t) out[t] = {h[last].x + vx * (t + 1), h[last].y + vy * (t + 1)};
  return out;
}

}  // namespace equidiff::eval
