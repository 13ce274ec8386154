// Evaluation metrics of docs/evaluation.md#metrics, accumulated over test samples: RMSE at 1..5 s (CS-LSTM
// definition) for a one-sample and a mean-of-N point estimate, mean L2, minADE/minFDE over the
// N samples, miss rate (best final error > 2 m), and the NLL of the ground truth under a
// Gaussian KDE of the samples. Also the constant-velocity baselines on the same samples.
#pragma once

#include <array>
#include <string>
#include <vector>

#include "equidiff/scene.h"
#include "nlohmann/json.hpp"

namespace equidiff::eval {

inline constexpr std::array<int, 5> kHorizonSteps = {4, 9, 14, 19, 24};  // 1..5 s at 5 Hz

// Squared-error and L2 accumulators for one point estimate.
struct PointMetrics {
  std::array<double, 5> sq{}, l2{};
  int64_t n = 0;
  void Add(const std::vector<Point>& prediction, const std::vector<Point>& truth);
  nlohmann::json ToJson() const;  // rmse and mean_l2 per horizon
};

struct SampleMetrics {
  PointMetrics one_sample, mean_of_samples;
  double ade_sum = 0, fde_sum = 0;
  int64_t misses = 0, n = 0;
  std::array<double, 5> nll{};
  double miss_threshold = 2.0;
  void Add(const std::vector<std::vector<Point>>& samples, const std::vector<Point>& truth);
  nlohmann::json ToJson() const;
};

// Constant velocity from the last displacement, or from the mean of the last `window` ones.
std::vector<Point> ConstantVelocity(const std::vector<Point>& history, int window, int future_len);

// -log density of `y` under a Gaussian KDE of `points` (Scott's bandwidth on the sample
// covariance, as scipy.stats.gaussian_kde; a 1e-4 m^2 floor keeps it finite for collapsed sets).
double KdeNll(const std::vector<Point>& points, Point y);

// The same for one coordinate (Scott's 1-D factor n^(-1/5), the same 1e-4 m^2 floor): with the
// samples projected on the target's heading frame, it splits the NLL into along-track and
// cross-track parts (docs/evaluation.md#calibration-along-and-across-the-heading-measured).
double KdeNll1d(const std::vector<double>& values, double y);

}  // namespace equidiff::eval
