// Per-scene errors kept for the honest-protocol statistics (docs/evaluation.md): 95 % intervals
// from resampling vehicles (scenes of one vehicle are strongly correlated, so resampling scenes
// would give intervals that are far too narrow), errors split along and across the target's
// heading (the I-80 file has no measured lateral position), and the part of the mean-of-N error
// that only comes from averaging N samples.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <vector>

#include "equidiff/scene.h"
#include "nlohmann/json.hpp"

namespace equidiff::eval {

// Squared errors at the five horizons (1..5 s).
using HorizonSq = std::array<double, 5>;

struct SceneErrors {
  int32_t vehicle = 0;
  bool standing_still = false;  // the heading is the fallback (0, 1): see Heading
  HorizonSq model{}, model_along{}, model_cross{};  // mean of the N samples
  HorizonSq cv{}, cv_along{}, cv_cross{};           // constant velocity, last 0.2 s
  // tr(Cov of the N samples) / N: the expected squared error that averaging only N samples adds
  // to the error of the model's true mean. Subtracting it estimates the mean-of-infinity error.
  HorizonSq averaging{};
  // Calibration in the heading frame, per horizon: the 1-D KDE NLL of the truth under the
  // samples' along- and cross-track coordinates, and 1 where the truth lies outside the samples'
  // range (for N samples from the right distribution that happens with probability 2 / (N + 1)).
  std::array<double, 5> nll_along{}, nll_cross{}, outside_along{}, outside_cross{};
  // Coverage of the reply's statistics (stats.h, computed from these samples): 1 where the truth
  // lies inside the 95 % predictive ellipse, within distance p50, within p90 of the samples' mean.
  std::array<double, 5> in_ellipse{}, in_p50{}, in_p90{};
};

// Unit heading of the target at "now": its last 1 s displacement, or its last displacement if
// that is under 0.5 m, or (0, 1) for a vehicle standing still (documented fallback).
Point Heading(const std::vector<Point>& history);
// The same without the fallback: nothing for a target that has not moved in its last step.
std::optional<Point> MovingHeading(const std::vector<Point>& history);

SceneErrors MakeSceneErrors(int32_t vehicle, const std::vector<Point>& history,
                            const std::vector<std::vector<Point>>& samples, const std::vector<Point>& cv,
                            const std::vector<Point>& truth);

// One scene's record for --scenes_json: its dataset index, vehicle, and every field above per
// horizon (the errors as squares, as kept).
nlohmann::json SceneErrorsJson(const SceneErrors& e, size_t dataset_index);

struct Interval {
  double value = 0, lo = 0, hi = 0;
};

// RMSE(model) / RMSE(cv) per horizon, with a percentile bootstrap over vehicles.
std::array<Interval, 5> RatioToCv(const std::vector<SceneErrors>& scenes, int resamples, uint64_t seed);

// The mean over scenes of one per-horizon field, with a percentile bootstrap over vehicles.
std::array<Interval, 5> MeanWithInterval(const std::vector<SceneErrors>& scenes,
                                         std::array<double, 5> SceneErrors::*field, int resamples, uint64_t seed);

// Everything above as JSON: ratios with intervals, along/cross RMSE, the averaging decomposition,
// and the along/cross calibration (mean and median NLL, share of truths outside the samples' range);
// "coverage": the ellipse / p50 / p90 coverage and the mean NLL along and across, each per
// horizon as [value, lo, hi] with 95 % vehicle-bootstrap intervals.
nlohmann::json ProtocolJson(const std::vector<SceneErrors>& scenes, int samples_per_scene, int resamples,
                            uint64_t seed);

}  // namespace equidiff::eval
