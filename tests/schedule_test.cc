// Schedules against their closed forms (docs/model.md#diffusion).
#include <cmath>

#include "equidiff/schedule.h"
#include "gtest/gtest.h"

namespace equidiff {
namespace {

TEST(ScheduleTest, BetasAreTheLinspaceAndAlphaBarsTheirProduct) {
  ModelConfig cfg;
  auto beta = Betas(cfg);
  auto abar = AlphaBars(cfg);
  ASSERT_EQ(beta.size(), 200u);
  EXPECT_DOUBLE_EQ(beta.front(), 1e-4);
  EXPECT_DOUBLE_EQ(beta.back(), 5e-2);
  double prod = 1;
  for (int k = 0; k < 200; ++k) {
    EXPECT_NEAR(beta[k], 1e-4 + k * (5e-2 - 1e-4) / 199, 1e-15);
    prod *= 1 - beta[k];
    EXPECT_NEAR(abar[k], prod, 1e-15);
  }
  // Endpoint: log abar_K = sum_k log(1 - beta_k) = -5.0959 (numpy, float64).
  EXPECT_NEAR(std::log(abar.back()), -5.095872116146901, 1e-9);
}

TEST(ScheduleTest, DdpmCoefficients) {
  ModelConfig cfg;
  Schedule s = DdpmSchedule(cfg);
  auto beta = Betas(cfg);
  auto abar = AlphaBars(cfg);
  ASSERT_EQ(s.iterations(), 200);
  for (int i = 0; i < 200; ++i) {
    const int k = 199 - i;
    EXPECT_EQ(s.timesteps[i], k);
    EXPECT_FLOAT_EQ(s.a[i], 1 / std::sqrt(1 - beta[k]));
    EXPECT_FLOAT_EQ(s.b[i], -beta[k] / std::sqrt(1 - abar[k]) / std::sqrt(1 - beta[k]));
    EXPECT_FLOAT_EQ(s.sigma[i], k == 0 ? 0.0f : std::sqrt(beta[k]));  // paper: sigma_k = sqrt(beta_k)
  }
}

TEST(ScheduleTest, DdimTimestepsAndCoefficients) {
  ModelConfig cfg;
  auto abar = AlphaBars(cfg);
  for (int steps : {10, 20, 50, 200}) {
    auto s = DdimSchedule(cfg, steps);
    ASSERT_TRUE(s.ok());
    ASSERT_EQ(s->iterations(), steps);
    EXPECT_EQ(s->timesteps.front(), 199);
    EXPECT_EQ(s->timesteps.back(), 0);
    for (int i = 0; i < steps; ++i) {
      if (i) EXPECT_LT(s->timesteps[i], s->timesteps[i - 1]);
      const double cur = abar[s->timesteps[i]], prev = i + 1 < steps ? abar[s->timesteps[i + 1]] : 1.0;
      // eta = 0: x' = sqrt(abar') x0_hat + sqrt(1 - abar') eps, x0_hat = (x - sqrt(1-abar) eps)/sqrt(abar)
      EXPECT_FLOAT_EQ(s->a[i], std::sqrt(prev / cur));
      EXPECT_NEAR(s->b[i], std::sqrt(1 - prev) - std::sqrt(prev * (1 - cur) / cur), 1e-6);
      EXPECT_EQ(s->sigma[i], 0.0f);
    }
  }
  // A noise-free DDIM pass on an exact eps oracle recovers x0: x_k = sqrt(abar) x0 + sqrt(1-abar) eps.
  auto s = DdimSchedule(cfg, 20);
  const double x0 = 0.7, eps = -1.3;
  double x = std::sqrt(abar[199]) * x0 + std::sqrt(1 - abar[199]) * eps;
  for (int i = 0; i < 20; ++i) x = s->a[i] * x + s->b[i] * eps;
  EXPECT_NEAR(x, x0, 1e-5);
}

TEST(ScheduleTest, DdimRejectsBadStepCounts) {
  ModelConfig cfg;
  EXPECT_FALSE(DdimSchedule(cfg, 1).ok());
  EXPECT_FALSE(DdimSchedule(cfg, 201).ok());
  EXPECT_NE(DdimSchedule(cfg, 0).status().message().find("DDIM steps"), std::string::npos);
}

}  // namespace
}  // namespace equidiff
