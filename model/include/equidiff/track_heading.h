// Which way a track points, from its last points: the one helper behind every heading the
// project takes (model/src/track_heading.cc). Two rules are built on it, for two jobs:
// - RecentHeading (threshold kStillMetres = 5 cm): the frames the model computes in, the
//   target's compute frame (scene_frame.h) and its noise frame (noise_frame.h);
// - TravelHeading (1 s only when at least 0.5 m, so that the jitter of a slow car does not set
//   the axis): what "along the heading" means in the numbers reported, the calibration's
//   along/across scaling (CalibrationHeading) and the replies' along/cross-track spreads
//   (HeadingOf); the evaluator's MovingHeading is the same without the whole-history fallback.
#pragma once

#include <optional>
#include <vector>

#include "equidiff/scene.h"

namespace equidiff {

// Below this displacement a target counts as standing still for the model's frames.
inline constexpr double kStillMetres = 0.05;
// Below this 1 s displacement calibration and evaluation do not take the 1 s heading.
inline constexpr double kCalibrationMovingMetres = 0.5;
// Points in one second at the model's 5 Hz.
inline constexpr int kPointsPerSecond = 5;

// The unit direction of the track's displacement over its last `back` points (from point
// n-1-back to point n-1), if the track has them and the displacement is at least `min_metres`.
std::optional<Point> DisplacementHeading(const std::vector<Point>& track, int back, double min_metres);

// The displacement over the last 1 s, else over the last step (0.2 s), each when at least
// kStillMetres; nullopt for a target standing still over both.
std::optional<Point> RecentHeading(const std::vector<Point>& track);

// The displacement over the last 1 s when at least kCalibrationMovingMetres, else over the last
// step, else over the whole history (each at least 1e-9 m); nullopt for a target that never moved.
std::optional<Point> TravelHeading(const std::vector<Point>& track);

}  // namespace equidiff
