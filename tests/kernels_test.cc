// The vector kernels of the denoiser (model/src/attention_kernels.h, vn_kernels.h) against plain
// double-precision references, at sizes with and without vector tails (the shipped and fixture
// models only have channel counts that are multiples of 8). ctest runs this file under every
// EQUIDIFF_KERNELS level too, so each instruction-set version is checked.
#include <cmath>
#include <random>
#include <vector>

#include "attention_kernels.h"
#include "gtest/gtest.h"
#include "vn_kernels.h"

namespace equidiff {
namespace {

std::vector<float> Random(std::mt19937& gen, int n, float lo = -1, float hi = 1) {
  std::uniform_real_distribution<float> u(lo, hi);
  std::vector<float> v(n);
  for (float& x : v) x = u(gen);
  return v;
}

constexpr double kTol = 1e-5;  // float sums of up to ~40 terms of size ~1

TEST(KernelsTest, HeadScoresMatchADoubleSum) {
  std::mt19937 gen(1);
  for (int g : {1, 3, 8, 13, 32})
    for (int n : {0, 1, 7, 8, 9, 17, 32}) {
      auto q = Random(gen, 2 * g), k = Random(gen, 2 * g), kt = Random(gen, 2 * g * std::max(n, 1));
      std::vector<float> scores(1 + n, -99);
      const float scale = 0.3f;
      HeadScores({q.data(), q.data() + g, k.data(), k.data() + g, kt.data(), kt.data() + g * n, g, n, scale, scores.data()});
      double self = 0;
      for (int i = 0; i < 2 * g; ++i) self += double(q[i]) * k[i];
      EXPECT_NEAR(scores[0], self * scale, kTol) << "g " << g << " n " << n;
      for (int j = 0; j < n; ++j) {
        double s = 0;
        for (int d = 0; d < 2; ++d)
          for (int i = 0; i < g; ++i) s += double(q[d * g + i]) * kt[(d * g + i) * n + j];
        EXPECT_NEAR(scores[1 + j], s * scale, kTol) << "g " << g << " n " << n << " token " << j;
      }
    }
}

TEST(KernelsTest, HeadValuesMatchADoubleSum) {
  std::mt19937 gen(2);
  for (int g : {1, 3, 8, 13, 32})
    for (int n : {0, 1, 9, 32}) {
      const int ldz = g + 5;  // the head's channels sit inside a taller matrix
      auto w = Random(gen, 1 + n, 0, 1), zself = Random(gen, 2 * g), z = Random(gen, ldz * 2 * std::max(n, 1));
      std::vector<float> ox(g, -99), oy(g, -99);
      HeadValues({w.data(), zself.data(), zself.data() + g, z.data(), ldz, g, n, ox.data(), oy.data()});
      for (int i = 0; i < g; ++i) {
        double x = double(w[0]) * zself[i], y = double(w[0]) * zself[g + i];
        for (int j = 0; j < n; ++j) {
          x += double(w[1 + j]) * z[2 * j * ldz + i];
          y += double(w[1 + j]) * z[(2 * j + 1) * ldz + i];
        }
        EXPECT_NEAR(ox[i], x, kTol) << "g " << g << " n " << n << " channel " << i;
        EXPECT_NEAR(oy[i], y, kTol) << "g " << g << " n " << n << " channel " << i;
      }
    }
}

TEST(KernelsTest, VnLayerNormMatchesADoubleReference) {
  std::mt19937 gen(3);
  for (int c : {1, 5, 8, 12, 33, 128}) {
    auto vx = Random(gen, c), vy = Random(gen, c), gamma = Random(gen, c, 0.5f, 1.5f), beta = Random(gen, c, -0.1f, 0.1f);
    std::vector<float> ox(c), oy(c);
    const float eps2 = 1e-6f, ln_eps = 1e-5f;
    VnLayerNormRow({vx.data(), vy.data(), gamma.data(), beta.data(), c, eps2, ln_eps, ox.data(), oy.data()});
    std::vector<double> n(c);
    double mean = 0, var = 0;
    for (int i = 0; i < c; ++i) mean += n[i] = std::sqrt(double(vx[i]) * vx[i] + double(vy[i]) * vy[i] + eps2);
    mean /= c;
    for (int i = 0; i < c; ++i) var += (n[i] - mean) * (n[i] - mean);
    const double inv = 1 / std::sqrt(var / c + ln_eps);
    for (int i = 0; i < c; ++i) {
      const double scale = ((n[i] - mean) * inv * gamma[i] + beta[i]) / n[i];
      // Relative: a channel's scale divides by its norm, which can be small.
      EXPECT_NEAR(ox[i], vx[i] * scale, 1e-4 * (1 + std::abs(vx[i] * scale))) << "c " << c << " channel " << i;
      EXPECT_NEAR(oy[i], vy[i] * scale, 1e-4 * (1 + std::abs(vy[i] * scale))) << "c " << c << " channel " << i;
    }
  }
}

TEST(KernelsTest, VnReluKeepsOrProjectsEachChannel) {
  std::mt19937 gen(4);
  for (int c : {1, 7, 8, 9, 128}) {
    auto qx = Random(gen, c), qy = Random(gen, c), kx = Random(gen, c), ky = Random(gen, c);
    std::vector<float> ox(c), oy(c);
    const float eps = 1e-6f;
    VnReluRow({qx.data(), qy.data(), kx.data(), ky.data(), c, eps, ox.data(), oy.data()});
    for (int i = 0; i < c; ++i) {
      const double dot = double(qx[i]) * kx[i] + double(qy[i]) * ky[i];
      const double f = dot >= 0 ? 0 : dot / (double(kx[i]) * kx[i] + double(ky[i]) * ky[i] + eps);
      EXPECT_NEAR(ox[i], qx[i] - f * kx[i], 1e-5) << "c " << c << " channel " << i;
      EXPECT_NEAR(oy[i], qy[i] - f * ky[i], 1e-5) << "c " << c << " channel " << i;
      if (dot >= 0) EXPECT_EQ(ox[i], qx[i]) << "a kept channel is q itself";
    }
  }
}

}  // namespace
}  // namespace equidiff
