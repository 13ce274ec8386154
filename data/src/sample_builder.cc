#include "equidiff/data/sample_builder.h"

#include <algorithm>
#include <climits>
#include <unordered_map>

namespace equidiff::data {
namespace {

struct Track {
  int32_t first_frame = 0;
  std::vector<Point> pos;     // indexed by (frame - first_frame) / frame_step
  std::vector<bool> present;
};

}  // namespace

Split SplitForVehicle(int32_t vehicle, int32_t max_vehicle, const BuildOptions& o) {
  if (vehicle <= o.train_fraction * max_vehicle) return Split::kTrain;
  if (vehicle <= o.val_fraction * max_vehicle) return Split::kVal;
  return Split::kTest;
}

bool SplitForWindow(int32_t first, int32_t last, int32_t period_first, int32_t period_last,
                    const BuildOptions& o, Split* split) {
  const double span = period_last - period_first;
  const double val_start = period_first + o.time_val_start * span;
  const double test_start = period_first + o.time_test_start * span;
  if (last < val_start - o.time_gap_frames) {
    *split = Split::kTrain;
  } else if (first >= val_start && last < test_start - o.time_gap_frames) {
    *split = Split::kVal;
  } else if (first >= test_start) {
    *split = Split::kTest;
  } else {
    return false;
  }
  return true;
}

std::vector<Sample> BuildSamples(const std::vector<NgsimRow>& rows, const ModelConfig& cfg,
                                 const BuildOptions& o, BuildStats* stats) {
  BuildStats local;
  BuildStats& st = stats ? *stats : local;
  st.rows += static_cast<int64_t>(rows.size());
  const int step = o.frame_step;
  // Tracks at 5 Hz: keep frames on the global even grid so that all vehicles share timestamps.
  std::unordered_map<int32_t, std::pair<int32_t, int32_t>> span;  // vehicle -> [min, max] frame
  int32_t max_vehicle = 0;
  int32_t period_first = INT32_MAX, period_last = INT32_MIN;
  for (const NgsimRow& r : rows) {
    if (r.frame % step) continue;
    period_first = std::min(period_first, r.frame);
    period_last = std::max(period_last, r.frame);
    auto [it, fresh] = span.try_emplace(r.vehicle, r.frame, r.frame);
    if (!fresh) {
      it->second.first = std::min(it->second.first, r.frame);
      it->second.second = std::max(it->second.second, r.frame);
    }
    max_vehicle = std::max(max_vehicle, r.vehicle);
  }
  std::unordered_map<int32_t, Track> tracks;
  std::unordered_map<int32_t, std::vector<int32_t>> at_frame;  // frame -> vehicles present
  for (const auto& [v, s] : span) {
    Track& t = tracks[v];
    t.first_frame = s.first;
    const size_t n = (s.second - s.first) / step + 1;
    t.pos.resize(n);
    t.present.assign(n, false);
  }
  for (const NgsimRow& r : rows) {
    if (r.frame % step) continue;
    Track& t = tracks[r.vehicle];
    const size_t i = (r.frame - t.first_frame) / step;
    if (!t.present[i]) at_frame[r.frame].push_back(r.vehicle);
    t.pos[i] = {r.x, r.y};
    t.present[i] = true;
  }
  st.vehicles += static_cast<int64_t>(tracks.size());
  for (auto& [f, vs] : at_frame) std::sort(vs.begin(), vs.end());  // deterministic candidate order

  auto history = [&](const Track& t, int32_t frame, int max_points) {
    std::vector<Point> h;
    for (int32_t f = frame; f >= t.first_frame && static_cast<int>(h.size()) < max_points; f -= step) {
      const size_t i = (f - t.first_frame) / step;
      if (!t.present[i]) break;
      h.push_back(t.pos[i]);
    }
    std::reverse(h.begin(), h.end());
    return h;
  };

  std::vector<int32_t> vehicles;
  for (const auto& [v, _] : tracks) vehicles.push_back(v);
  std::sort(vehicles.begin(), vehicles.end());
  std::vector<Sample> out;
  const int hist = cfg.history_len, fut = cfg.future_len;
  for (int32_t v : vehicles) {
    const Track& t = tracks[v];
    const int n = static_cast<int>(t.pos.size());
    const int stride = std::max(1, o.sample_stride / step);
    for (int now = hist - 1; now + fut < n; now += stride) {
      bool complete = true;
      for (int i = now - hist + 1; i <= now + fut && complete; ++i) complete = t.present[i];
      if (!complete) {
        ++st.dropped_gap;
        continue;
      }
      Sample s;
      s.vehicle = v;
      s.frame = t.first_frame + now * step;
      if (o.split_rule == SplitRule::kTime) {
        const int32_t first = s.frame - (hist - 1) * step, last = s.frame + fut * step;
        if (!SplitForWindow(first, last, period_first, period_last, o, &s.split)) {
          ++st.dropped_time_gap;
          continue;
        }
      } else {
        s.split = SplitForVehicle(v, max_vehicle, o);
      }
      s.scene.target.assign(t.pos.begin() + now - hist + 1, t.pos.begin() + now + 1);
      s.future.assign(t.pos.begin() + now + 1, t.pos.begin() + now + fut + 1);
      std::vector<std::vector<Point>> candidates;
      for (int32_t u : at_frame[s.frame]) {
        if (u == v) continue;
        std::vector<Point> h = history(tracks[u], s.frame, hist);
        if (h.size() >= 2) candidates.push_back(std::move(h));  // a neighbour needs a velocity
      }
      s.scene.neighbours = SelectNeighbours(s.scene.target, candidates, cfg);
      st.neighbours_total += static_cast<int64_t>(s.scene.neighbours.size());
      ++st.per_split[static_cast<int>(s.split)];
      ++st.samples;
      out.push_back(std::move(s));
    }
  }
  return out;
}

}  // namespace equidiff::data
