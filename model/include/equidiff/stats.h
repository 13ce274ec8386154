// Uncertainty statistics of a set of sampled trajectories, per future step: mean, covariance,
// 95 % ellipse, along/cross-track spread relative to the target's heading, and percentiles of
// the distance from the mean. Pure maths: shared by the server, the client and the evaluator.
#pragma once

#include <vector>

#include "equidiff/scene.h"

namespace equidiff {

struct StepStats {
  double t = 0;
  Point mean;
  double cov_xx = 0, cov_xy = 0, cov_yy = 0;
  double semi_major = 0, semi_minor = 0, angle = 0;  // 95 % ellipse
  double along_std = 0, cross_std = 0;
  double p50 = 0, p90 = 0, p99 = 0;
};

// samples[i][t]: sample i, future step t. heading: direction of travel now (any length; the
// x axis when zero). dt: seconds between steps.
std::vector<StepStats> ComputeStepStats(const std::vector<std::vector<Point>>& samples, Point heading, double dt);

// Heading of a target: its last displacement.
Point HeadingOf(const std::vector<Point>& history);

// The q-quantile (0..1) of v, interpolating linearly between order statistics like numpy's
// default; sorts v in place. 0 for an empty v.
double Percentile(std::vector<double>& v, double q);

}  // namespace equidiff
