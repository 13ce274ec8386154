// The kernels of the denoiser (equidiff/gemm.h, model/src/attention_kernels.h, vn_kernels.h) against plain
// double-precision references, at sizes with and without vector tails (the shipped and fixture
// models only have channel counts that are multiples of 8). ctest runs this file under every
// EQUIDIFF_KERNELS level too, so each instruction-set version is checked.
#include <cmath>
#include <random>
#include <vector>

#include "attention_kernels.h"
#include "equidiff/gemm.h"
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

// Column-major m x k A and k x n B with padded leading dimensions, as the denoiser's matrices can be.
struct GemmCase {
  int m, k, n, lda, ldb, ldc;
};

TEST(KernelsTest, GemmMatchesADoubleSum) {
  std::mt19937 gen(5);
  // Row counts around the AVX-512 tile (16) and block (64), the model's 25-row output map and
  // 39-wide lift, and column counts across register blocks and tails.
  for (int m : {1, 15, 16, 17, 25, 48, 63, 64, 65, 128, 200, 384})
    for (int k : {1, 39, 128})
      for (int n : {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 40}) {
        const GemmCase g{m, k, n, m + 3, k + 2, m + 1};
        auto a = Random(gen, g.lda * k), b = Random(gen, g.ldb * n);
        std::vector<float> c(g.ldc * n, -99);
        Gemm(a.data(), g.lda, b.data(), g.ldb, c.data(), g.ldc, m, k, n);
        for (int j = 0; j < n; ++j) {
          for (int i = 0; i < m; ++i) {
            double s = 0;
            for (int p = 0; p < k; ++p) s += double(a[p * g.lda + i]) * b[j * g.ldb + p];
            ASSERT_NEAR(c[j * g.ldc + i], s, 1e-6 * k + 1e-6) << "m " << m << " k " << k << " n " << n << " (" << i << ", " << j << ")";
          }
          ASSERT_EQ(c[j * g.ldc + m], -99) << "wrote past row m: m " << m << " k " << k << " n " << n;
        }
      }
}

// What makes batching bit-identical: a column gives the same bits alone as at any place in a
// wider product (the attention's products have one column per sample row; the channel maps two).
TEST(KernelsTest, GemmColumnIsBitIdenticalAloneAndInAnyPlace) {
  std::mt19937 gen(6);
  for (int m : {25, 128, 384}) {
    const int k = 128, wide = 46;
    auto a = Random(gen, m * k), b = Random(gen, k * wide);
    std::vector<float> all(m * wide), alone(m), pair(2 * m);
    Gemm(a.data(), m, b.data(), k, all.data(), m, m, k, wide);
    for (int j = 0; j < wide; ++j) {
      Gemm(a.data(), m, b.data() + j * k, k, alone.data(), m, m, k, 1);
      for (int i = 0; i < m; ++i) ASSERT_EQ(alone[i], all[j * m + i]) << "m " << m << " column " << j << " row " << i;
      if (j + 1 == wide) continue;
      Gemm(a.data(), m, b.data() + j * k, k, pair.data(), m, m, k, 2);
      for (int i = 0; i < 2 * m; ++i) ASSERT_EQ(pair[i], all[j * m + i]) << "m " << m << " columns from " << j << " element " << i;
    }
  }
}

TEST(KernelsTest, SelfScoreMatchesADoubleSum) {
  std::mt19937 gen(1);
  for (int g : {1, 3, 8, 13, 31, 32, 33, 64, 70}) {
    auto q = Random(gen, 2 * g), k = Random(gen, 2 * g);
    float score = -99;
    SelfScore({q.data(), q.data() + g, k.data(), k.data() + g, g, 0.3f, &score});
    double want = 0;
    for (int i = 0; i < 2 * g; ++i) want += double(q[i]) * k[i];
    EXPECT_NEAR(score, want * 0.3, kTol) << "g " << g;
  }
}

TEST(KernelsTest, HeadSoftmaxMatchesADoubleSoftmax) {
  std::mt19937 gen(7);
  for (int count : {1, 2, 7, 8, 9, 15, 16, 17, 31, 32, 33, 48, 49})
    for (float spread : {0.1f, 5.0f, 40.0f, 200.0f}) {  // 200: some weights underflow to 0
      auto w = Random(gen, (count + 15) / 16 * 16, -spread, spread);
      const std::vector<float> scores(w.begin(), w.begin() + count);
      for (size_t j = count; j < w.size(); ++j) w[j] = std::nanf("");  // the buffer's tail may hold anything
      HeadSoftmax({w.data(), count});
      double top = scores[0], sum = 0;
      for (float x : scores) top = std::max<double>(top, x);
      for (float x : scores) sum += std::exp(x - top);
      double total = 0;
      for (int j = 0; j < count; ++j) {
        const double want = std::exp(scores[j] - top) / sum;
        EXPECT_NEAR(w[j], want, 2e-7 + 2e-6 * want) << "count " << count << " spread " << spread << " entry " << j;
        total += w[j];
      }
      EXPECT_NEAR(total, 1.0, 1e-5) << "count " << count << " spread " << spread;
    }
}

// A NaN score must not come out as a finite weight (the server refuses non-finite results).
TEST(KernelsTest, HeadSoftmaxKeepsANaNScoreNaN) {
  std::vector<float> w(16, 0.0f);
  w[0] = 0.5f, w[1] = std::nanf(""), w[2] = -1.0f;
  HeadSoftmax({w.data(), 3});
  EXPECT_TRUE(std::isnan(w[1]));
}

TEST(KernelsTest, GatedAddMatchesADoubleReferenceAndLeavesThePaddingAlone) {
  std::mt19937 gen(4);
  for (int c : {1, 5, 8, 13, 128})
    for (int cols : {1, 2, 5}) {
      const int ld = c + 3;  // rows past c belong to nobody: they must not change
      auto gate = Random(gen, c), in = Random(gen, ld * cols), out = Random(gen, ld * cols);
      const std::vector<float> before = out;
      GatedAdd({gate.data(), in.data(), out.data(), c, ld, cols});
      for (int j = 0; j < cols; ++j)
        for (int i = 0; i < ld; ++i) {
          const int e = j * ld + i;
          const double want = i < c ? double(before[e]) + double(gate[i]) * in[e] : before[e];
          EXPECT_NEAR(out[e], want, 1e-6) << "c " << c << " column " << j << " row " << i;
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
