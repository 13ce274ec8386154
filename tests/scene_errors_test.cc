// The honest-protocol statistics of the evaluator (docs/evaluation.md): the heading frame and its
// fallbacks, the split of an error along and across the heading, the averaging term of a mean of
// N samples, the vehicle bootstrap of the ratio to constant velocity, and the calibration split
// along and across the heading (1-D KDE NLL, truths outside the samples' range).
#include "equidiff/eval/scene_errors.h"

#include <cmath>

#include "equidiff/eval/metrics.h"
#include "gtest/gtest.h"

namespace equidiff::eval {
namespace {

std::vector<Point> Line(Point start, Point step, int n) {
  std::vector<Point> p;
  for (int i = 0; i < n; ++i) p.push_back({start.x + i * step.x, start.y + i * step.y});
  return p;
}

TEST(Heading, LastSecondThenLastStepThenFallback) {
  Point u = Heading(Line({0, 0}, {3, 4}, 15));
  EXPECT_NEAR(u.x, 0.6, 1e-12);
  EXPECT_NEAR(u.y, 0.8, 1e-12);
  // Under 0.5 m in the last second: the last step decides.
  std::vector<Point> creeping = Line({0, 0}, {0, 0}, 14);
  creeping.push_back({-0.01, 0});
  u = Heading(creeping);
  EXPECT_NEAR(u.x, -1.0, 1e-12);
  u = Heading(Line({5, 5}, {0, 0}, 15));  // standing still
  EXPECT_EQ(u.x, 0.0);
  EXPECT_EQ(u.y, 1.0);
  EXPECT_FALSE(MovingHeading(Line({5, 5}, {0, 0}, 15)).has_value());
  EXPECT_TRUE(MovingHeading(creeping).has_value());
  const SceneErrors still = MakeSceneErrors(1, Line({5, 5}, {0, 0}, 15), {Line({5, 5}, {0, 0}, 25)},
                                            Line({5, 5}, {0, 0}, 25), Line({5, 5}, {0, 0}, 25));
  EXPECT_TRUE(still.standing_still);
  EXPECT_NEAR(ProtocolJson({still}, 1, 10, 1)["calibration"]["standing_still_share"].get<double>(), 1.0, 1e-12);
}

TEST(SceneErrors, SplitsAlongAndAcrossAndMeasuresAveraging) {
  const std::vector<Point> history = Line({0, 0}, {1, 0}, 15);  // heading +x
  std::vector<Point> truth = Line({15, 0}, {1, 0}, 25);
  std::vector<Point> cv = truth;
  for (auto& p : cv) p.y += 2.0;  // CV wrong by 2 m across the heading
  // Two samples, +-1 m along the heading around the truth + 3 m along.
  std::vector<std::vector<Point>> samples(2, truth);
  for (auto& p : samples[0]) p.x += 4.0;
  for (auto& p : samples[1]) p.x += 2.0;
  const SceneErrors e = MakeSceneErrors(7, history, samples, cv, truth);
  EXPECT_EQ(e.vehicle, 7);
  for (int h = 0; h < 5; ++h) {
    EXPECT_NEAR(e.model[h], 9.0, 1e-12);
    EXPECT_NEAR(e.model_along[h], 9.0, 1e-12);
    EXPECT_NEAR(e.model_cross[h], 0.0, 1e-12);
    EXPECT_NEAR(e.cv_cross[h], 4.0, 1e-12);
    EXPECT_NEAR(e.cv_along[h], 0.0, 1e-12);
    EXPECT_NEAR(e.averaging[h], 2.0 / 2.0, 1e-12);  // unbiased variance 2 m^2, over N = 2
  }
}

SceneErrors Uniform(int32_t vehicle, double model_sq, double cv_sq) {
  SceneErrors e;
  e.vehicle = vehicle;
  e.model.fill(model_sq);
  e.cv.fill(cv_sq);
  return e;
}

TEST(RatioToCv, ExactWhenEveryVehicleAgrees) {
  std::vector<SceneErrors> s;
  for (int v = 0; v < 20; ++v) s.push_back(Uniform(v, 4.0, 16.0));
  for (const Interval& i : RatioToCv(s, 500, 1)) {
    EXPECT_NEAR(i.value, 0.5, 1e-12);
    EXPECT_NEAR(i.lo, 0.5, 1e-12);
    EXPECT_NEAR(i.hi, 0.5, 1e-12);
  }
}

TEST(RatioToCv, ResamplesVehiclesNotScenes) {
  // Two vehicles with many scenes each, one better and one worse than CV: resampling scenes would
  // give a tight interval; resampling the two vehicles must span both vehicles' ratios.
  std::vector<SceneErrors> s;
  for (int k = 0; k < 200; ++k) s.push_back(Uniform(1, 1.0, 4.0));   // ratio 0.5
  for (int k = 0; k < 200; ++k) s.push_back(Uniform(2, 9.0, 4.0));   // ratio 1.5
  const auto r = RatioToCv(s, 2000, 3);
  EXPECT_NEAR(r[4].value, std::sqrt(10.0 / 8.0), 1e-12);
  EXPECT_NEAR(r[4].lo, 0.5, 1e-9);   // both draws from vehicle 1
  EXPECT_NEAR(r[4].hi, 1.5, 1e-9);   // both draws from vehicle 2
}

TEST(ProtocolJson, EstimatesTheModelMeanByRemovingTheAveragingTerm) {
  std::vector<SceneErrors> s(10, Uniform(1, 5.0, 5.0));
  for (auto& e : s) e.averaging.fill(1.0);
  const nlohmann::json j = ProtocolJson(s, 20, 100, 1);
  EXPECT_EQ(j["vehicles"], 1);
  EXPECT_NEAR(j["averaging"]["rmse_mean_of_samples"][4].get<double>(), std::sqrt(5.0), 1e-12);
  EXPECT_NEAR(j["averaging"]["rmse_model_mean_estimate"][4].get<double>(), 2.0, 1e-12);
  EXPECT_NEAR(j["averaging"]["rms_averaging_term"][4].get<double>(), 1.0, 1e-12);
}

TEST(KdeNll1d, MatchesTheClosedFormForTwoSamples) {
  // Samples -1 and +1: unbiased variance 2, Scott's 1-D factor 2^(-1/5), so the kernel variance
  // is 2 * 2^(-2/5) + 1e-4; at y = 0 both kernels give the same density.
  const double bw2 = 2.0 * std::pow(2.0, -0.4) + 1e-4;
  EXPECT_NEAR(KdeNll1d({-1.0, 1.0}, 0.0), 0.5 / bw2 + 0.5 * std::log(2 * M_PI * bw2), 1e-12);
  // Translation moves nothing; a collapsed set is kept finite by the floor.
  EXPECT_NEAR(KdeNll1d({99.0, 101.0}, 100.0), KdeNll1d({-1.0, 1.0}, 0.0), 1e-9);
  EXPECT_NEAR(KdeNll1d({3.0, 3.0}, 4.0), 0.5 / 1e-4 + 0.5 * std::log(2 * M_PI * 1e-4), 1e-6);
}

TEST(SceneErrors, SplitsCalibrationAlongAndAcrossTheHeading) {
  // Heading +y; samples spread 1 m along it and collapsed across it; the truth is inside the
  // along-track range and 0.5 m to the side of every sample.
  const std::vector<Point> history = Line({0, 0}, {0, 1}, 15);
  const std::vector<Point> truth = Line({0.5, 15}, {0, 1}, 25);
  std::vector<std::vector<Point>> samples;
  for (double d : {-1.0, 0.0, 1.0}) {
    samples.push_back(Line({0, 15 + d}, {0, 1}, 25));
  }
  const SceneErrors e = MakeSceneErrors(1, history, samples, truth, truth);
  std::vector<double> along = {-1.0, 0.0, 1.0}, cross = {0.0, 0.0, 0.0};
  for (int h = 0; h < 5; ++h) {
    EXPECT_EQ(e.outside_along[h], 0.0);
    EXPECT_EQ(e.outside_cross[h], 1.0);
    // Cross-track is x turned: u = (0, 1), so c = -x.
    EXPECT_NEAR(e.nll_cross[h], KdeNll1d(cross, -0.5), 1e-9);
    EXPECT_NEAR(e.nll_along[h], KdeNll1d(along, 0.0), 1e-9);
  }
  EXPECT_GT(e.nll_cross[4], 1000.0);  // the floor's 1e-4 m^2 against 0.5 m: far outside
  const nlohmann::json j = ProtocolJson({e, e, e}, 3, 10, 1)["calibration"];
  EXPECT_NEAR(j["outside_range_cross"][2].get<double>(), 1.0, 1e-12);
  EXPECT_NEAR(j["outside_range_along"][2].get<double>(), 0.0, 1e-12);
  EXPECT_NEAR(j["outside_range_if_calibrated"].get<double>(), 0.5, 1e-12);
  EXPECT_NEAR(j["nll_cross"]["median"][0].get<double>(), e.nll_cross[0], 1e-12);
}

}  // namespace
}  // namespace equidiff::eval
