// Scene builder invariants on the real subset: lengths, 0.2 s spacing, radius, nearest 32,
// vehicle-disjoint splits, no future in any history; and the dataset file round trip.
#include <array>
#include <climits>
#include <cmath>
#include <map>
#include <set>

#include "equidiff/data/dataset_io.h"
#include "equidiff/data/sample_builder.h"
#include "gtest/gtest.h"

namespace equidiff::data {
namespace {

class BuilderTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    auto rows = ReadNgsimFile(EQUIDIFF_NGSIM_SUBSET);
    ASSERT_TRUE(rows.ok());
    rows_ = new std::vector<NgsimRow>(std::move(*rows));
    samples_ = new std::vector<Sample>(BuildSamples(*rows_, ModelConfig{}, BuildOptions{}, &stats_));
  }
  static std::vector<NgsimRow>* rows_;
  static std::vector<Sample>* samples_;
  static BuildStats stats_;
};
std::vector<NgsimRow>* BuilderTest::rows_;
std::vector<Sample>* BuilderTest::samples_;
BuildStats BuilderTest::stats_;

TEST_F(BuilderTest, CountsAndShapes) {
  EXPECT_EQ(stats_.rows, 155604);
  EXPECT_EQ(stats_.vehicles, 290);
  EXPECT_EQ(stats_.samples, static_cast<int64_t>(samples_->size()));
  EXPECT_GT(samples_->size(), 60000u);
  for (const Sample& s : *samples_) {
    ASSERT_EQ(s.scene.target.size(), 15u);
    ASSERT_EQ(s.future.size(), 25u);
    ASSERT_LE(s.scene.neighbours.size(), 32u);
    ASSERT_EQ(s.frame % 2, 0);
  }
}

TEST_F(BuilderTest, PositionsMatchTheRawRowsAt5Hz) {
  std::map<std::pair<int, int>, std::pair<double, double>> at;
  for (const auto& r : *rows_) at[{r.vehicle, r.frame}] = {r.x, r.y};
  for (size_t i = 0; i < samples_->size(); i += 997) {
    const Sample& s = (*samples_)[i];
    for (int t = 0; t < 15; ++t) {
      auto p = at.at({s.vehicle, s.frame - 2 * (14 - t)});
      EXPECT_EQ(s.scene.target[t].x, p.first);
      EXPECT_EQ(s.scene.target[t].y, p.second);
    }
    for (int t = 0; t < 25; ++t) EXPECT_EQ(s.future[t].y, at.at({s.vehicle, s.frame + 2 * (t + 1)}).second);
  }
}

TEST_F(BuilderTest, NeighboursAreWithinRadiusNearestFirstAndEndNow) {
  std::map<std::pair<int, int>, std::pair<double, double>> at;
  std::map<int, std::vector<int>> present;
  for (const auto& r : *rows_) {
    at[{r.vehicle, r.frame}] = {r.x, r.y};
    if (r.frame % 2 == 0) present[r.frame].push_back(r.vehicle);
  }
  for (size_t i = 0; i < samples_->size(); i += 251) {
    const Sample& s = (*samples_)[i];
    const Point now = s.scene.target.back();
    double last = -1;
    for (const auto& n : s.scene.neighbours) {
      const double d = std::hypot(n.back().x - now.x, n.back().y - now.y);
      EXPECT_LE(d, 50.0);
      EXPECT_GE(d, last);  // nearest first
      last = d;
      EXPECT_GE(n.size(), 2u);
    }
    // Every vehicle present now within 50 m (with 2+ points) is a neighbour when fewer than 32.
    int expected = 0;
    for (int v : present[s.frame]) {
      if (v == s.vehicle || !at.count({v, s.frame - 2})) continue;
      auto p = at.at({v, s.frame});
      if (std::hypot(p.first - now.x, p.second - now.y) <= 50.0) ++expected;
    }
    EXPECT_EQ(static_cast<int>(s.scene.neighbours.size()), std::min(expected, 32));
  }
}

TEST_F(BuilderTest, NoFutureLeaksIntoHistories) {
  // Every history point (target and neighbours) is at or before "now": each neighbour's last
  // point is its position at the sample's frame.
  std::map<std::pair<int, int>, std::pair<double, double>> at;
  for (const auto& r : *rows_) at[{r.vehicle, r.frame}] = {r.x, r.y};
  std::map<std::pair<double, double>, std::set<int>> frames_of;  // position -> frames it occurs
  for (const auto& [k, p] : at) frames_of[p].insert(k.second);
  for (size_t i = 0; i < samples_->size(); i += 503)
    for (const auto& n : (*samples_)[i].scene.neighbours)
      for (const Point& p : n) EXPECT_LE(*frames_of.at({p.x, p.y}).begin(), (*samples_)[i].frame);
}

TEST_F(BuilderTest, SplitsAreVehicleDisjointAndFollowTheRule) {
  std::map<int, Split> split_of;
  int max_id = 0;
  for (const auto& r : *rows_) max_id = std::max(max_id, r.vehicle);
  std::array<int, 3> count{};
  for (const Sample& s : *samples_) {
    auto [it, fresh] = split_of.emplace(s.vehicle, s.split);
    EXPECT_EQ(it->second, s.split) << "vehicle " << s.vehicle << " in two splits";
    EXPECT_EQ(s.split, SplitForVehicle(s.vehicle, max_id, BuildOptions{}));
    ++count[static_cast<int>(s.split)];
  }
  for (int c : count) EXPECT_GT(c, 0);
}

// The time split (docs/data.md): train, gap, val, gap, test, and no window of one part shares a
// frame with a window of another or comes within the gap of it.
TEST_F(BuilderTest, TimeSplitKeepsPartsApartByTheGap) {
  BuildOptions o;
  o.split_rule = SplitRule::kTime;
  BuildStats st;
  const std::vector<Sample> timed = BuildSamples(*rows_, ModelConfig{}, o, &st);
  EXPECT_EQ(st.samples + st.dropped_time_gap, stats_.samples);  // every window is kept or counted
  EXPECT_GT(st.dropped_time_gap, 0);
  const ModelConfig cfg;
  const int32_t before = (cfg.history_len - 1) * o.frame_step, after = cfg.future_len * o.frame_step;
  std::array<int32_t, 3> first{INT32_MAX, INT32_MAX, INT32_MAX}, last{INT32_MIN, INT32_MIN, INT32_MIN};
  for (const Sample& s : timed) {
    const int p = static_cast<int>(s.split);
    first[p] = std::min(first[p], s.frame - before);
    last[p] = std::max(last[p], s.frame + after);
  }
  for (int p = 0; p < 3; ++p) ASSERT_GT(st.per_split[p], 1000) << "part " << p;
  EXPECT_GE(first[1] - last[0], o.time_gap_frames);  // train ends a gap before val starts
  EXPECT_GE(first[2] - last[1], o.time_gap_frames);  // val ends a gap before test starts
}

TEST(SplitForWindow, AssignsWholeWindowsAndRefusesStraddlers) {
  BuildOptions o;  // val from 55 %, test from 70 %, 300-frame gaps
  Split s;
  ASSERT_TRUE(SplitForWindow(0, 100, 0, 10000, o, &s));
  EXPECT_EQ(s, Split::kTrain);
  EXPECT_FALSE(SplitForWindow(5000, 5300, 0, 10000, o, &s));  // ends inside the gap before val
  ASSERT_TRUE(SplitForWindow(5500, 6000, 0, 10000, o, &s));
  EXPECT_EQ(s, Split::kVal);
  EXPECT_FALSE(SplitForWindow(6600, 6800, 0, 10000, o, &s));  // the gap before test
  EXPECT_FALSE(SplitForWindow(6900, 7100, 0, 10000, o, &s));  // straddles the test boundary
  ASSERT_TRUE(SplitForWindow(7000, 7100, 0, 10000, o, &s));
  EXPECT_EQ(s, Split::kTest);
}

TEST_F(BuilderTest, GapsAreDroppedAndCounted) {
  // Remove one 5 Hz point from the middle of the first vehicle's track.
  const int vehicle = rows_->front().vehicle;
  const int frame = (rows_->front().frame + 1) / 2 * 2 + 200;
  std::vector<NgsimRow> rows;
  for (const auto& r : *rows_)
    if (!(r.vehicle == vehicle && r.frame == frame)) rows.push_back(r);
  ASSERT_EQ(rows.size() + 1, rows_->size());
  BuildStats st;
  auto s = BuildSamples(rows, ModelConfig{}, BuildOptions{}, &st);
  EXPECT_EQ(st.dropped_gap, 40);  // every window of 40 points that contains the missing frame
  EXPECT_EQ(s.size() + 40, samples_->size());
}

TEST_F(BuilderTest, DatasetFileRoundTrip) {
  std::vector<const Sample*> part;
  for (size_t i = 0; i < samples_->size(); i += 100) part.push_back(&(*samples_)[i]);
  const std::string path = ::testing::TempDir() + "ds.safetensors";
  ASSERT_TRUE(WriteDataset(path, part, ModelConfig{}, {{"split", "test"}}).ok());
  auto ds = ReadDataset(path, ModelConfig{});
  ASSERT_TRUE(ds.ok()) << ds.status();
  ASSERT_EQ(ds->samples.size(), part.size());
  for (size_t i = 0; i < part.size(); ++i) {
    const Sample& a = *part[i];
    const Sample& b = ds->samples[i];
    EXPECT_EQ(a.vehicle, b.vehicle);
    EXPECT_EQ(a.frame, b.frame);
    ASSERT_EQ(a.scene.neighbours.size(), b.scene.neighbours.size());
    EXPECT_FLOAT_EQ(float(a.future[24].y), float(b.future[24].y));
    for (size_t j = 0; j < a.scene.neighbours.size(); ++j)
      EXPECT_EQ(a.scene.neighbours[j].size(), b.scene.neighbours[j].size());
  }
  EXPECT_EQ(ds->metadata.at("split"), "test");
}

}  // namespace
}  // namespace equidiff::data
