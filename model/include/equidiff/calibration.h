// Spread calibration of a target's sample set: the samples' deviations from their mean, split
// along and across the target's heading, are scaled by factors per horizon that were fitted on
// validation data (docs/calibration.md) and shipped in the weights' metadata ("calibration").
// The mean of the samples is unchanged; the statistics of stats.h are then those of the
// calibrated samples. Pure maths, no threads.
#pragma once

#include <map>
#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace equidiff {

struct Point;  // scene.h (which includes config.h, which includes this)

struct Calibration {
  // Knots: horizons in seconds (increasing), and the along- and cross-track scales there. Between
  // knots the scales are interpolated linearly in time, outside them held at the nearest knot.
  // No knots: the identity.
  std::vector<double> horizons_s, along, across;
  std::string note;  // what it was fitted on (free text, reported by GetModelInfo)

  bool IsIdentity() const;
  // (along, across) scales at time t seconds.
  std::pair<double, double> ScalesAt(double t) const;
};

// The heading frame the calibration uses: TravelHeading (track_heading.h: the last 1 s
// displacement when at least 0.5 m, else the last displacement, else the whole history's);
// (0, 0) for a target that never moved, which ApplyCalibration then scales alike in every
// direction, so no map axis enters.
Point CalibrationHeading(const std::vector<Point>& history);

// Parses the metadata entry "calibration" (JSON: {"horizons_s": [...], "along": [...],
// "across": [...], "note": "..."}); no entry gives the identity. INVALID_ARGUMENT names what is
// wrong (lengths differ, a scale not finite and > 0, horizons not increasing).
absl::StatusOr<Calibration> CalibrationFromMetadata(const std::map<std::string, std::string>& metadata);
absl::StatusOr<Calibration> ParseCalibration(const std::string& json);
std::string CalibrationJson(const Calibration& c);

// samples[i][t] (world frame, step t at time dt * (t + 1)): every sample's deviation from the
// samples' mean at step t becomes along * (its along-track part) + across * (its cross-track
// part) in the frame of CalibrationHeading(history). Steps where both scales are exactly 1 are
// left untouched, so the identity changes nothing, bit for bit.
void ApplyCalibration(const Calibration& c, const std::vector<Point>& history, double dt,
                      std::vector<std::vector<Point>>* samples);

}  // namespace equidiff
