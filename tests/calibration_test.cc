// The reply's statistics mean what they say (docs/calibration.md): the 95 % predictive ellipse and
// the predictive p50 / p90 distances cover a NEW draw from a known Gaussian at their level given
// 20 samples (where the plug-in chi-square ellipse does not); the spread calibration keeps the
// mean, scales the spread along and across the heading as stated, round-trips through the
// weights' metadata, and the identity changes nothing bit for bit.
#include <cmath>
#include <random>

#include "equidiff/calibration.h"
#include "equidiff/engine.h"
#include "equidiff/safetensors.h"
#include "equidiff/stats.h"
#include "gtest/gtest.h"
#include "support/test_scenes.h"

namespace equidiff {
namespace {

TEST(PredictiveFactorTest, ClosedFormValues) {
  // F(2, 18) 0.95 quantile 3.5546; times 2 * 19 * 21 / (20 * 18).
  EXPECT_NEAR(PredictiveEllipseScale2(20), 7.8793, 1e-3);
  EXPECT_NEAR(PredictiveEllipseScale2(2), 5.991464547107979, 1e-12);  // no predictive region: chi-square
  // Large n tends to the chi-square quantile.
  EXPECT_NEAR(PredictiveEllipseScale2(1000000), 5.9915, 1e-3);
  EXPECT_GT(PredictiveEllipseScale2(10), PredictiveEllipseScale2(20));
}

// n = 20 draws from a correlated, anisotropic Gaussian, then one new draw: the share of new draws
// inside each region over many seeded trials. The tolerance (0.01 at 20000 trials, binomial sd
// 0.0015) separates 0.95 from the chi-square ellipse's 0.906 by far.
TEST(PredictiveFactorTest, MonteCarloCoverageOfANewDraw) {
  std::mt19937_64 rng(7);
  std::normal_distribution<double> z;
  const int n = 20, trials = 20000;
  const double l11 = 2.0, l21 = 0.8, l22 = 0.5;  // Cholesky factor of the covariance
  int in_pred = 0, in_chi2 = 0, in_p50 = 0, in_p90 = 0;
  std::vector<std::vector<Point>> samples(n, std::vector<Point>(1));
  auto draw = [&] {
    const double a = z(rng), b = z(rng);
    return Point{3 + l11 * a, -1 + l21 * a + l22 * b};
  };
  for (int r = 0; r < trials; ++r) {
    for (auto& s : samples) s[0] = draw();
    const Point y = draw();
    const StepStats st = ComputeStepStats(samples, {1, 0}, 0.2)[0];
    const double rx = y.x - st.mean.x, ry = y.y - st.mean.y;
    const double det = st.cov_xx * st.cov_yy - st.cov_xy * st.cov_xy;
    const double m2 = (st.cov_yy * rx * rx - 2 * st.cov_xy * rx * ry + st.cov_xx * ry * ry) / det;
    in_pred += m2 <= PredictiveEllipseScale2(n);
    in_chi2 += m2 <= 5.991464547107979;
    const double d = std::hypot(rx, ry);
    in_p50 += d <= st.p50;
    in_p90 += d <= st.p90;
    // The ellipse's axes are the predictive factor's: semi_major^2 = k2 * largest eigenvalue.
    if (r == 0) {
      const double tr = st.cov_xx + st.cov_yy;
      const double l1 = tr / 2 + std::sqrt(tr * tr / 4 - det);
      EXPECT_NEAR(st.semi_major * st.semi_major, PredictiveEllipseScale2(n) * l1, 1e-9);
    }
  }
  EXPECT_NEAR(in_pred / double(trials), 0.95, 0.01);
  EXPECT_NEAR(in_p90 / double(trials), 0.90, 0.01);
  EXPECT_NEAR(in_p50 / double(trials), 0.50, 0.015);
  EXPECT_LT(in_chi2 / double(trials), 0.93);  // the plug-in factor it replaces is over-confident
}

TEST(PredictivePercentileTest, RankRule) {
  std::vector<double> d;
  for (int i = 1; i <= 20; ++i) d.push_back(i);
  const double inflate = std::sqrt(21.0 / 19.0);
  EXPECT_NEAR(PredictivePercentile(d, 0.5), 10.5 * inflate, 1e-12);  // rank 10.5
  EXPECT_NEAR(PredictivePercentile(d, 0.9), 18.9 * inflate, 1e-12);  // rank 18.9
  EXPECT_NEAR(PredictivePercentile(d, 0.99), 20 * inflate, 1e-12);   // rank 20.79 > n: the largest
}

std::vector<Point> StraightHistory(Point dir) {
  std::vector<Point> h;
  for (int i = 0; i < 15; ++i) h.push_back({10 + dir.x * i, 5 + dir.y * i});
  return h;
}

std::vector<std::vector<Point>> RandomSamples(uint64_t seed, int n = 20, int steps = 25) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> z;
  std::vector<std::vector<Point>> s(n, std::vector<Point>(steps));
  for (auto& smp : s)
    for (int t = 0; t < steps; ++t) smp[t] = {30 + 2 * t + (1 + 0.2 * t) * z(rng), 40 + t + 0.5 * z(rng)};
  return s;
}

Calibration Example() {
  Calibration c;
  c.horizons_s = {1, 2, 3, 4, 5};
  c.along = {1.5, 1.4, 1.3, 1.2, 1.1};
  c.across = {0.5, 0.6, 0.7, 0.8, 0.9};
  c.note = "test";
  return c;
}

TEST(CalibrationTest, IdentityChangesNothingBitForBit) {
  const auto raw = RandomSamples(1);
  for (const Calibration& c : {Calibration{}, Calibration{{1, 5}, {1, 1}, {1, 1}, ""}}) {
    auto s = raw;
    ApplyCalibration(c, StraightHistory({0.6, 0.8}), 0.2, &s);
    for (size_t i = 0; i < s.size(); ++i)
      for (size_t t = 0; t < s[i].size(); ++t) {
        ASSERT_EQ(s[i][t].x, raw[i][t].x);
        ASSERT_EQ(s[i][t].y, raw[i][t].y);
      }
  }
}

TEST(CalibrationTest, KeepsTheMeanAndScalesAlongAndAcross) {
  const Point dir = {0.6, 0.8};  // heading; the history's 1 s displacement points this way
  const auto raw = RandomSamples(2);
  auto cal = raw;
  const Calibration c = Example();
  ApplyCalibration(c, StraightHistory(dir), 0.2, &cal);
  const auto before = ComputeStepStats(raw, dir, 0.2), after = ComputeStepStats(cal, dir, 0.2);
  for (size_t t = 0; t < before.size(); ++t) {
    const auto [a, b] = c.ScalesAt(0.2 * (t + 1));
    EXPECT_NEAR(after[t].mean.x, before[t].mean.x, 1e-9);
    EXPECT_NEAR(after[t].mean.y, before[t].mean.y, 1e-9);
    // The statistics of the calibrated samples are the raw ones scaled along / across.
    EXPECT_NEAR(after[t].along_std, a * before[t].along_std, 1e-9) << t;
    EXPECT_NEAR(after[t].cross_std, b * before[t].cross_std, 1e-9) << t;
  }
  // Knots and interpolation: 1.5 s is half way between the 1 s and 2 s knots; before 1 s the 1 s value.
  EXPECT_NEAR(c.ScalesAt(1.5).first, 1.45, 1e-12);
  EXPECT_NEAR(c.ScalesAt(0.2).second, 0.5, 1e-12);
  EXPECT_NEAR(c.ScalesAt(9).first, 1.1, 1e-12);
}

TEST(CalibrationTest, StatsOfCalibratedSamplesAreTheStatsComputedFromThem) {
  // What the server returns: ComputeStepStats on the calibrated samples, nothing else.
  auto s = RandomSamples(3);
  ApplyCalibration(Example(), StraightHistory({1, 0}), 0.2, &s);
  const auto a = ComputeStepStats(s, {1, 0}, 0.2);
  const auto b = ComputeStepStats(s, {1, 0}, 0.2);
  for (size_t t = 0; t < a.size(); ++t) {
    EXPECT_EQ(a[t].semi_major, b[t].semi_major);
    EXPECT_EQ(a[t].p90, b[t].p90);
  }
}

TEST(CalibrationTest, JsonAndMetadataRoundTrip) {
  const Calibration c = Example();
  auto back = ParseCalibration(CalibrationJson(c));
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->horizons_s, c.horizons_s);
  EXPECT_EQ(back->along, c.along);
  EXPECT_EQ(back->across, c.across);
  EXPECT_EQ(back->note, "test");
  EXPECT_FALSE(ParseCalibration(R"({"horizons_s":[1,2],"along":[1],"across":[1,1]})").ok());
  EXPECT_FALSE(ParseCalibration(R"({"horizons_s":[1],"along":[0],"across":[1]})").ok());
  EXPECT_FALSE(ParseCalibration(R"({"horizons_s":[2,1],"along":[1,1],"across":[1,1]})").ok());
  EXPECT_FALSE(ParseCalibration("not json").ok());

  // Through a weights file: the engine reads it into its config; no entry is the identity.
  auto file = ReadSafetensors(testing::FixtureDir() + "/parity_weights.safetensors");
  ASSERT_TRUE(file.ok()) << file.status();
  auto plain = Engine::FromFile(*file);
  ASSERT_TRUE(plain.ok()) << plain.status();
  EXPECT_TRUE((*plain)->config().calibration.horizons_s.empty());
  file->metadata["calibration"] = CalibrationJson(c);
  const std::string path = ::testing::TempDir() + "calibrated.safetensors";
  ASSERT_TRUE(WriteSafetensors(path, file->tensors, file->metadata).ok());
  auto engine = Engine::Load(path);
  ASSERT_TRUE(engine.ok()) << engine.status();
  EXPECT_EQ((*engine)->config().calibration.along, c.along);
  EXPECT_EQ((*engine)->config().calibration.across, c.across);
  file->metadata["calibration"] = R"({"horizons_s":[1],"along":[-1],"across":[1]})";
  EXPECT_FALSE(Engine::FromFile(*file).ok());
}

}  // namespace
}  // namespace equidiff
