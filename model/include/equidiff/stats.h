// Uncertainty statistics of a set of sampled trajectories, per future step: mean, covariance,
// 95 % ellipse, along/cross-track spread relative to the target's heading, and percentiles of
// the distance from the mean. Pure maths: shared by the server, the client and the evaluator.
//
// What they promise (docs/calibration.md): the ellipse and the distance percentiles are
// predictive regions for ONE NEW DRAW from the distribution the n samples came from, allowing
// for the mean and covariance being estimated from those n samples: if the samples are n
// draws from a bivariate normal, a new draw falls inside the ellipse with probability 0.95
// (exactly), and within distance p50 / p90 of the samples' mean with probability about 0.50 /
// 0.90 (for any smooth distribution of the same shape). The plug-in ellipse (chi-square 5.991
// on the sample covariance) covers only about 0.906 for n = 20.
#pragma once

#include <vector>

#include "equidiff/scene.h"

namespace equidiff {

struct StepStats {
  double t = 0;
  Point mean;
  double cov_xx = 0, cov_xy = 0, cov_yy = 0;
  double semi_major = 0, semi_minor = 0, angle = 0;  // 95 % predictive ellipse (PredictiveEllipseScale2)
  double along_std = 0, cross_std = 0;               // sample standard deviations (n - 1)
  double p50 = 0, p90 = 0, p99 = 0;                  // predictive distance percentiles (PredictivePercentile)
};

// samples[i][t]: sample i, future step t. heading: direction of travel now (any length; the
// x axis when zero). dt: seconds between steps.
std::vector<StepStats> ComputeStepStats(const std::vector<std::vector<Point>>& samples, Point heading, double dt);

// The squared Mahalanobis radius of the 95 % (coverage) prediction ellipse for a new draw from a
// bivariate normal whose mean and covariance are estimated from n draws (n - 1 denominator):
// 2 (n - 1) (n + 1) / (n (n - 2)) * F^-1(coverage; 2, n - 2), with the F(2, m) quantile in closed
// form, m / 2 * ((1 - coverage)^(-2 / m) - 1). For n < 3 no such region exists: the plug-in
// chi-square quantile -2 ln(1 - coverage) (5.991 at 0.95).
double PredictiveEllipseScale2(size_t n, double coverage = 0.95);

// The distance from the samples' mean within which a new draw falls with probability q: the
// order statistic of rank q (n + 1) (1-based, interpolated linearly between ranks; below rank 1
// the smallest, above rank n the largest) of the n samples' distances from their mean, times
// sqrt((n + 1) / (n - 1)) because a new draw is farther from the mean than the draws that made
// it (variance (1 + 1/n) against (1 - 1/n)). For q (n + 1) > n (p99 with fewer than 99 samples)
// it is the largest distance (inflated), which promises about n / (n + 1), not q. Sorts d.
double PredictivePercentile(std::vector<double>& d, double q);

// Heading of a target for the along/cross-track statistics: TravelHeading (track_heading.h), the
// calibration's, unit length; the x axis for a target that never moved.
Point HeadingOf(const std::vector<Point>& history);

// The q-quantile (0..1) of v, interpolating linearly between order statistics like numpy's
// default; sorts v in place. 0 for an empty v.
double Percentile(std::vector<double>& v, double q);

}  // namespace equidiff
