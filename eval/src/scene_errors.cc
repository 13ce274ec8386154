#include "equidiff/eval/scene_errors.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <map>
#include <optional>
#include <random>

#include "equidiff/eval/metrics.h"
#include "equidiff/stats.h"
#include "equidiff/track_heading.h"

namespace equidiff::eval {
namespace {

double Sum(const std::vector<SceneErrors>& s, const std::vector<int>& idx, HorizonSq SceneErrors::*field, int h) {
  double total = 0;
  for (int i : idx) total += (s[i].*field)[h];
  return total;
}

// RMSE of one field per horizon over all scenes.
std::array<double, 5> Rmse(const std::vector<SceneErrors>& s, HorizonSq SceneErrors::*field) {
  std::array<double, 5> r{};
  for (int h = 0; h < 5; ++h) {
    double total = 0;
    for (const auto& e : s) total += (e.*field)[h];
    r[h] = s.empty() ? 0.0 : std::sqrt(total / s.size());
  }
  return r;
}

nlohmann::json ToJson(const std::array<double, 5>& v) { return nlohmann::json(std::vector<double>(v.begin(), v.end())); }

// A vector's components along the unit heading u and across it (to its left).
double Along(double dx, double dy, Point u) { return dx * u.x + dy * u.y; }
double Across(double dx, double dy, Point u) { return u.x * dy - u.y * dx; }

// Along- and cross-track coordinates of the samples and the truth at step t: their NLL and
// whether the truth lies outside the samples' range.
void AddCalibration(const std::vector<std::vector<Point>>& samples, Point truth, int t, Point u, size_t h,
                    SceneErrors* e) {
  std::vector<double> along, cross;
  for (const auto& s : samples) {
    along.push_back(Along(s[t].x, s[t].y, u));
    cross.push_back(Across(s[t].x, s[t].y, u));
  }
  const double ya = Along(truth.x, truth.y, u), yc = Across(truth.x, truth.y, u);
  auto outside = [](const std::vector<double>& v, double y) {
    const auto [lo, hi] = std::minmax_element(v.begin(), v.end());
    return (y < *lo || y > *hi) ? 1.0 : 0.0;
  };
  e->nll_along[h] = KdeNll1d(along, ya);
  e->nll_cross[h] = KdeNll1d(cross, yc);
  e->outside_along[h] = outside(along, ya);
  e->outside_cross[h] = outside(cross, yc);
}

// Mean and median over scenes of one calibration field, per horizon.
nlohmann::json MeanAndMedian(const std::vector<SceneErrors>& s, std::array<double, 5> SceneErrors::*field) {
  nlohmann::json mean = nlohmann::json::array(), median = nlohmann::json::array();
  for (int h = 0; h < 5; ++h) {
    std::vector<double> v;
    for (const auto& e : s) v.push_back((e.*field)[h]);
    double total = 0;
    for (double x : v) total += x;
    mean.push_back(v.empty() ? 0.0 : total / v.size());
    std::sort(v.begin(), v.end());
    median.push_back(v.empty() ? 0.0 : v[v.size() / 2]);
  }
  return {{"mean", mean}, {"median", median}};
}

// The share of scenes whose heading frame is the fallback: there, "along" and "across" are the
// map's axes and do not turn with the scene.
double StandingStillShare(const std::vector<SceneErrors>& s) {
  double still = 0;
  for (const auto& e : s) still += e.standing_still;
  return s.empty() ? 0.0 : still / s.size();
}

}  // namespace

Point Heading(const std::vector<Point>& h) { return MovingHeading(h).value_or(Point{0, 1}); }

std::optional<Point> MovingHeading(const std::vector<Point>& h) {
  if (auto u = DisplacementHeading(h, kPointsPerSecond, kCalibrationMovingMetres)) return u;
  return DisplacementHeading(h, 1, 1e-9);
}

SceneErrors MakeSceneErrors(int32_t vehicle, const std::vector<Point>& history,
                            const std::vector<std::vector<Point>>& samples, const std::vector<Point>& cv,
                            const std::vector<Point>& truth) {
  SceneErrors e;
  e.vehicle = vehicle;
  e.standing_still = !MovingHeading(history).has_value();
  const Point u = Heading(history);
  const double n = static_cast<double>(samples.size());
  for (size_t h = 0; h < kHorizonSteps.size(); ++h) {
    const int t = kHorizonSteps[h];
    double mx = 0, my = 0;
    for (const auto& s : samples) mx += s[t].x, my += s[t].y;
    mx /= n;
    my /= n;
    double var = 0;  // unbiased trace of the sample covariance
    for (const auto& s : samples) var += (s[t].x - mx) * (s[t].x - mx) + (s[t].y - my) * (s[t].y - my);
    e.averaging[h] = samples.size() > 1 ? var / (n - 1) / n : 0.0;
    auto split = [&](double dx, double dy, double* sq, double* along, double* cross) {
      const double a = Along(dx, dy, u), c = Across(dx, dy, u);
      *sq = dx * dx + dy * dy;
      *along = a * a;
      *cross = c * c;
    };
    split(mx - truth[t].x, my - truth[t].y, &e.model[h], &e.model_along[h], &e.model_cross[h]);
    split(cv[t].x - truth[t].x, cv[t].y - truth[t].y, &e.cv[h], &e.cv_along[h], &e.cv_cross[h]);
    AddCalibration(samples, truth[t], t, u, h, &e);
  }
  // Coverage of the statistics the server returns (frame-free: the heading does not matter here).
  const std::vector<StepStats> stats = ComputeStepStats(samples, HeadingOf(history), 0.2);
  const double k2 = PredictiveEllipseScale2(samples.size());
  for (size_t h = 0; h < kHorizonSteps.size() && !stats.empty(); ++h) {
    const int t = kHorizonSteps[h];
    const StepStats& st = stats[t];
    const double rx = truth[t].x - st.mean.x, ry = truth[t].y - st.mean.y;
    const double det = st.cov_xx * st.cov_yy - st.cov_xy * st.cov_xy;
    const double m2 = det > 0 ? (st.cov_yy * rx * rx - 2 * st.cov_xy * rx * ry + st.cov_xx * ry * ry) / det
                              : (rx == 0 && ry == 0 ? 0.0 : HUGE_VAL);
    const double d = std::hypot(rx, ry);
    e.in_ellipse[h] = m2 <= k2 ? 1.0 : 0.0;
    e.in_p50[h] = d <= st.p50 ? 1.0 : 0.0;
    e.in_p90[h] = d <= st.p90 ? 1.0 : 0.0;
  }
  return e;
}

nlohmann::json SceneErrorsJson(const SceneErrors& e, size_t dataset_index) {
  return {{"index", dataset_index},       {"vehicle", e.vehicle}, {"standing_still", e.standing_still},
          {"model_sq", ToJson(e.model)},  {"model_along_sq", ToJson(e.model_along)},
          {"model_cross_sq", ToJson(e.model_cross)}, {"cv_sq", ToJson(e.cv)},
          {"cv_along_sq", ToJson(e.cv_along)},       {"cv_cross_sq", ToJson(e.cv_cross)},
          {"nll_along", ToJson(e.nll_along)},        {"nll_cross", ToJson(e.nll_cross)},
          {"outside_along", ToJson(e.outside_along)}, {"outside_cross", ToJson(e.outside_cross)},
          {"in_ellipse", ToJson(e.in_ellipse)},       {"in_p50", ToJson(e.in_p50)},
          {"in_p90", ToJson(e.in_p90)}};
}

namespace {

// A statistic of some of the scenes (indices into them) at horizon h.
using HorizonStatistic = std::function<double(const std::vector<int>& idx, int h)>;

// `statistic` on every scene, with a 95% interval from `resamples` cluster-bootstrap draws:
// whole vehicles are drawn with replacement (a vehicle's scenes overlap in time, so they are not
// independent), each draw as many vehicles as there are. Same seed, same draws.
std::array<Interval, 5> ClusterBootstrap(const std::vector<SceneErrors>& s, const HorizonStatistic& statistic,
                                         int resamples, uint64_t seed) {
  std::map<int32_t, std::vector<int>> by_vehicle;
  for (size_t i = 0; i < s.size(); ++i) by_vehicle[s[i].vehicle].push_back(static_cast<int>(i));
  std::vector<const std::vector<int>*> groups;
  for (const auto& [v, idx] : by_vehicle) groups.push_back(&idx);
  std::vector<int> all(s.size());
  for (size_t i = 0; i < s.size(); ++i) all[i] = static_cast<int>(i);
  std::array<std::vector<double>, 5> draws;
  std::mt19937_64 rng(seed);
  std::uniform_int_distribution<size_t> pick(0, groups.empty() ? 0 : groups.size() - 1);
  for (int r = 0; r < resamples && !groups.empty(); ++r) {
    std::vector<int> idx;
    for (size_t g = 0; g < groups.size(); ++g) {
      const auto& members = *groups[pick(rng)];
      idx.insert(idx.end(), members.begin(), members.end());
    }
    for (int h = 0; h < 5; ++h) draws[h].push_back(statistic(idx, h));
  }
  std::array<Interval, 5> out{};
  for (int h = 0; h < 5; ++h) {
    out[h].value = statistic(all, h);
    auto& d = draws[h];
    std::sort(d.begin(), d.end());
    out[h].lo = d.empty() ? out[h].value : d[static_cast<size_t>(0.025 * (d.size() - 1))];
    out[h].hi = d.empty() ? out[h].value : d[static_cast<size_t>(std::ceil(0.975 * (d.size() - 1)))];
  }
  return out;
}

}  // namespace

std::array<Interval, 5> MeanWithInterval(const std::vector<SceneErrors>& s, std::array<double, 5> SceneErrors::*field,
                                         int resamples, uint64_t seed) {
  auto mean = [&](const std::vector<int>& idx, int h) {
    double total = 0;
    for (int i : idx) total += (s[i].*field)[h];
    return idx.empty() ? 0.0 : total / idx.size();
  };
  return ClusterBootstrap(s, mean, resamples, seed);
}

std::array<Interval, 5> RatioToCv(const std::vector<SceneErrors>& s, int resamples, uint64_t seed) {
  auto ratio = [&](const std::vector<int>& idx, int h) {
    const double cv = Sum(s, idx, &SceneErrors::cv, h);
    return cv > 0 ? std::sqrt(Sum(s, idx, &SceneErrors::model, h) / cv) : 0.0;
  };
  return ClusterBootstrap(s, ratio, resamples, seed);
}

nlohmann::json ProtocolJson(const std::vector<SceneErrors>& s, int samples_per_scene, int resamples, uint64_t seed) {
  std::map<int32_t, int> vehicles;
  for (const auto& e : s) ++vehicles[e.vehicle];
  nlohmann::json ratio = nlohmann::json::array();
  for (const Interval& i : RatioToCv(s, resamples, seed)) ratio.push_back({i.value, i.lo, i.hi});
  // Mean-of-infinity estimate: E|mean_N - y|^2 = |mu - y|^2 + tr(Cov)/N.
  std::array<double, 5> model_mean{}, averaging{};
  for (int h = 0; h < 5; ++h) {
    double m = 0, a = 0;
    for (const auto& e : s) m += e.model[h], a += e.averaging[h];
    model_mean[h] = s.empty() ? 0.0 : std::sqrt(std::max(0.0, (m - a) / s.size()));
    averaging[h] = s.empty() ? 0.0 : std::sqrt(a / s.size());
  }
  auto with_intervals = [&](std::array<double, 5> SceneErrors::*field) {
    nlohmann::json a = nlohmann::json::array();
    for (const Interval& i : MeanWithInterval(s, field, resamples, seed)) a.push_back({i.value, i.lo, i.hi});
    return a;
  };
  return {{"vehicles", vehicles.size()},
          {"coverage",
           {{"ellipse95", with_intervals(&SceneErrors::in_ellipse)},
            {"p50", with_intervals(&SceneErrors::in_p50)},
            {"p90", with_intervals(&SceneErrors::in_p90)},
            {"nll_along", with_intervals(&SceneErrors::nll_along)},
            {"nll_cross", with_intervals(&SceneErrors::nll_cross)},
            {"ellipse_scale2", PredictiveEllipseScale2(samples_per_scene)}}},
          {"bootstrap", {{"resamples", resamples}, {"unit", "vehicle"}, {"level", 0.95}}},
          {"rmse_ratio_to_cv", ratio},
          {"heading_frame",
           {{"model_along", ToJson(Rmse(s, &SceneErrors::model_along))},
            {"model_cross", ToJson(Rmse(s, &SceneErrors::model_cross))},
            {"cv_along", ToJson(Rmse(s, &SceneErrors::cv_along))},
            {"cv_cross", ToJson(Rmse(s, &SceneErrors::cv_cross))}}},
          {"averaging",
           {{"samples", samples_per_scene},
            {"rmse_mean_of_samples", ToJson(Rmse(s, &SceneErrors::model))},
            {"rmse_model_mean_estimate", ToJson(model_mean)},
            {"rms_averaging_term", ToJson(averaging)}}},
          {"calibration",
           {{"nll_along", MeanAndMedian(s, &SceneErrors::nll_along)},
            {"nll_cross", MeanAndMedian(s, &SceneErrors::nll_cross)},
            {"outside_range_along", MeanAndMedian(s, &SceneErrors::outside_along)["mean"]},
            {"outside_range_cross", MeanAndMedian(s, &SceneErrors::outside_cross)["mean"]},
            {"outside_range_if_calibrated", 2.0 / (samples_per_scene + 1)},
            {"standing_still_share", StandingStillShare(s)}}}};
}

}  // namespace equidiff::eval
