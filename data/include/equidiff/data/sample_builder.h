// Turns one NGSIM period (rows of one file) into model samples (docs/data.md#samples):
// 10 Hz -> 5 Hz (even frames), 15 history + 25 future points all present, neighbours chosen by
// the same SelectNeighbours the server uses, and a split: by vehicle id (70 / 10 / 20 % of the
// period's largest id, the literature's rule) or by time (docs/data.md: train, then val, then test
// periods of the file with an unused gap before val and before test, so no test window shares a
// second with a training window). Samples whose window has a gap inside the track are dropped and
// counted; with the time split, so are windows that fall in a gap.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "equidiff/config.h"
#include "equidiff/data/ngsim_reader.h"
#include "equidiff/scene.h"

namespace equidiff::data {

enum class Split { kTrain = 0, kVal = 1, kTest = 2 };

struct Sample {
  int32_t vehicle = 0;
  int32_t frame = 0;  // NGSIM frame of "now"
  Split split = Split::kTrain;
  Scene scene;                 // history and neighbours, NGSIM local frame, metres
  std::vector<Point> future;   // future_len points
};

struct BuildStats {
  int64_t rows = 0, vehicles = 0, samples = 0;
  int64_t dropped_gap = 0;          // windows inside a track with a missing frame
  int64_t dropped_time_gap = 0;     // time split: windows that overlap an unused gap
  int64_t neighbours_total = 0;
  std::array<int64_t, 3> per_split{};
};

enum class SplitRule { kVehicleId, kTime };

struct BuildOptions {
  int frame_step = 2;       // 10 Hz -> 5 Hz
  int sample_stride = 2;    // frames between a vehicle's samples (0.2 s)
  SplitRule split_rule = SplitRule::kVehicleId;
  double train_fraction = 0.7, val_fraction = 0.8;  // of the period's largest vehicle id
  // Time split: fractions of the period's frame range where val and test begin, and the unused
  // gap before each (10 Hz frames). A window belongs to a part only if it lies wholly inside it.
  double time_val_start = 0.55, time_test_start = 0.70;
  int32_t time_gap_frames = 300;  // 30 s
};

Split SplitForVehicle(int32_t vehicle, int32_t max_vehicle, const BuildOptions& options);

// The time split's part for a sample window [first, last] (10 Hz frames) of a period spanning
// [period_first, period_last]; false if the window touches a gap or straddles two parts.
bool SplitForWindow(int32_t first, int32_t last, int32_t period_first, int32_t period_last,
                    const BuildOptions& options, Split* split);

// `rows` is one period in any order. Samples come out sorted by (vehicle, frame).
std::vector<Sample> BuildSamples(const std::vector<NgsimRow>& rows, const ModelConfig& config,
                                 const BuildOptions& options, BuildStats* stats);

}  // namespace equidiff::data
