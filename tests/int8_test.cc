// The int8 path (docs/precision.md): the kernel against the exact integer sum of the same
// quantised inputs, whatever a column's place or the product's width; bit-identical batching
// within int8; int8 close to fp32 on the shipped weights; no allocation in a step; the fallback
// to bf16 and its log line. Tests that need AVX512-VNNI and BF16 skip, saying so, only where the
// CPU lacks them.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <vector>

#include "Eigen/Core"
#include "equidiff/gemm_int8.h"
#include "equidiff/precision.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "support/denoiser_rows.h"
#include "support/test_scenes.h"

namespace equidiff {
namespace {

using ::testing::HasSubstr;
using testing::LoadShipped;
using testing::MakeRows;
using testing::Rows;
using testing::RunDenoiser;
using testing::SameBits;

#define REQUIRE_INT8()                                                                                 \
  do {                                                                                                 \
    if (!CpuHasVnni() || !CpuHasBf16()) GTEST_SKIP() << "this CPU lacks AVX512-VNNI or AVX512-BF16";   \
    unsetenv("EQUIDIFF_DISABLE_BF16");                                                                 \
    unsetenv("EQUIDIFF_DISABLE_INT8");                                                                 \
  } while (0)

Eigen::MatrixXf Gaussian(int rows, int cols, std::mt19937& gen) {
  std::normal_distribution<float> n(0, 1);
  return Eigen::MatrixXf::NullaryExpr(rows, cols, [&] { return n(gen); });
}

// The kernel's arithmetic written out: W's rows and B's columns quantised as gemm_int8.h says,
// the integer sum of their products, times the two scales in the kernel's order.
Eigen::MatrixXf QuantisedProduct(const Eigen::MatrixXf& w, const Eigen::MatrixXf& b) {
  Eigen::MatrixXf c(w.rows(), b.cols());
  for (int j = 0; j < b.cols(); ++j) {
    const float bmax = Int8ColumnMax(b.col(j).data(), static_cast<int>(b.rows()));
    for (int i = 0; i < w.rows(); ++i) {
      const float wmax = w.row(i).cwiseAbs().maxCoeff();
      const float winv = wmax > 0 ? 127.0f / wmax : 0.0f;
      int32_t sum = 0;
      for (int e = 0; e < w.cols(); ++e)
        sum += static_cast<int>(std::nearbyint(w(i, e) * winv)) * (Int8Code(b(e, j), bmax) - 128);
      c(i, j) = static_cast<float>(sum) * (wmax / 127.0f) * (bmax / 127.0f);
    }
  }
  return c;
}

Eigen::MatrixXf RunGemm(const PackedInt8& packed, const Eigen::MatrixXf& b) {
  Eigen::MatrixXf c = Eigen::MatrixXf::Constant(packed.rows(), b.cols(), NAN);
  std::vector<uint32_t> scratch(GemmInt8ScratchSize(packed.cols()));
  GemmInt8(packed, b.data(), static_cast<int>(b.rows()), c.data(), packed.rows(), static_cast<int>(b.cols()),
           scratch.data());
  return c;
}

// Shapes with every tail: rows past a 16-lane tile and a 64-row block, k not a multiple of 4,
// columns past the 6-column register block and the 48-column pass; a zero row and column.
TEST(GemmInt8Test, MatchesTheIntegerSumOfTheQuantisedInputs) {
  REQUIRE_INT8();
  std::mt19937 gen(1);
  for (int m : {1, 17, 64, 128, 384})
    for (int k : {1, 5, 39, 128})
      for (int n : {0, 1, 7, 50, 101}) {
        Eigen::MatrixXf w = Gaussian(m, k, gen), b = Gaussian(k, n, gen);
        w.row(0).setZero();
        if (n > 2) b.col(2).setZero();
        const Eigen::MatrixXf got = RunGemm(PackedInt8(w.data(), m, m, k), b), want = QuantisedProduct(w, b);
        for (int j = 0; j < n; ++j)
          EXPECT_TRUE(SameBits(got.col(j).data(), want.col(j).data(), m)) << "m " << m << " k " << k << " column " << j;
        // And within quantisation error of the exact product: at most half a step of each operand.
        if (n > 0 && m > 1) {
          const Eigen::MatrixXf exact = w * b;
          const double bound = 0.02 * std::sqrt(double(k)) * exact.cwiseAbs().maxCoeff() + 1e-6;
          EXPECT_LT((got - exact).cwiseAbs().maxCoeff(), bound) << "m " << m << " k " << k << " n " << n;
        }
      }
}

TEST(GemmInt8Test, AColumnsResultDoesNotDependOnItsPlaceOrTheProductsWidth) {
  REQUIRE_INT8();
  std::mt19937 gen(2);
  const int m = 384, k = 128;
  const Eigen::MatrixXf w = Gaussian(m, k, gen), b = Gaussian(k, 130, gen);
  const PackedInt8 packed(w.data(), m, m, k);
  const Eigen::MatrixXf all = RunGemm(packed, b);
  for (int j : {0, 5, 6, 47, 48, 129}) {
    const Eigen::MatrixXf alone = RunGemm(packed, b.col(j));
    EXPECT_TRUE(SameBits(alone.data(), all.col(j).data(), m)) << "column " << j;
  }
}

TEST(Int8Test, SamplesAreBitIdenticalAloneAndInMixedBatches) {
  REQUIRE_INT8();
  auto engine = LoadShipped(Precision::kInt8);
  ASSERT_NE(engine, nullptr);
  ASSERT_EQ(engine->precision(), Precision::kInt8);
  testing::ExpectSamplesBitIdenticalAloneAndInMixedBatches(*engine);
}

TEST(Int8Test, DiffusionStepDoesNotAllocate) {
  REQUIRE_INT8();
  auto engine = LoadShipped(Precision::kInt8);
  ASSERT_NE(engine, nullptr);
  ASSERT_EQ(engine->precision(), Precision::kInt8);
  EXPECT_EQ(testing::MallocsDuringDiffusionSteps(*engine), 0u);
}

// Tolerance. Quantising both operands of a k = 128 product to 8 bits with one scale per weight
// row and per activation column rounds each by up to half a step of 1/127 of its largest
// element: about 2^-8 / sqrt(3) of the row's or column's maximum, several times bf16's 2^-9 of each
// element's own size, and 4 x 4 such products in sequence (the lift and the output map stay bf16).
// Measured on these rows (MakeRows' seed 21) with the weights shipped on 2026-12-24 (run 21):
// relative RMS 0.68 %, worst element 8.0 % of the output's RMS (bf16: 0.34 % and 2.6 %). The bounds, 2 % and
// 20 %, leave a factor of about 2.9 and 2.5; a wrong quad order, a lost offset or a
// mis-scaled row is off by far more. Like bf16's, the worst element sits at a small step.
TEST(Int8Test, DenoiserOutputIsCloseToFp32OnTheShippedWeights) {
  REQUIRE_INT8();
  auto fp32 = LoadShipped(Precision::kFp32);
  auto int8 = LoadShipped(Precision::kInt8);
  ASSERT_TRUE(fp32 && int8);
  ASSERT_EQ(int8->precision(), Precision::kInt8);
  ASSERT_FALSE(int8->bf16_weights()->int8_blocks.empty());
  Rows a = MakeRows(*fp32, 400, 21), b = MakeRows(*int8, 400, 21);
  RunDenoiser(*fp32, a, 400);
  RunDenoiser(*int8, b, 400);
  const testing::Departure d = testing::MeasureDeparture(a, b);
  std::printf("int8 vs fp32 eps: relative RMS %.4f, worst element %.4f of the output's RMS (row %zu, step %d), "
              "99.9th percentile %.4f; worst at steps 0-9 / 10-49 / 50-199: %.4f / %.4f / %.4f\n", d.relative_rms,
              d.worst, d.worst_row, a.k[d.worst_row], d.p999, d.worst_by_step[0], d.worst_by_step[1],
              d.worst_by_step[2]);
  EXPECT_LT(d.relative_rms, 0.02);
  EXPECT_LT(d.worst, 0.20);
  // And it is not the bf16 engine: the square maps really ran in int8.
  auto bf16 = LoadShipped(Precision::kBf16);
  Rows c = MakeRows(*bf16, 400, 21);
  RunDenoiser(*bf16, c, 400);
  EXPECT_GT(testing::MeasureDeparture(c, b).relative_rms, 0.001);
}

TEST(Int8Test, FallsBackToBf16WithOneLogLineWhenDisabled) {
  REQUIRE_INT8();
  setenv("EQUIDIFF_DISABLE_INT8", "1", 1);
  std::string log;
  std::unique_ptr<Engine> fallback;
  {
    testing::LogCapture capture;
    fallback = LoadShipped(Precision::kInt8);
    log = capture.text();
  }
  unsetenv("EQUIDIFF_DISABLE_INT8");
  ASSERT_NE(fallback, nullptr);
  EXPECT_EQ(fallback->precision(), Precision::kBf16);
  EXPECT_TRUE(fallback->bf16_weights()->int8_blocks.empty());
  EXPECT_THAT(log, HasSubstr("int8 requested"));
  EXPECT_THAT(log, HasSubstr("using bf16"));
  EXPECT_EQ(std::count(log.begin(), log.end(), '\n'), 1) << log;
  EXPECT_EQ(ResolvePrecision(Precision::kInt8), Precision::kInt8);
}

TEST(Int8Test, WithoutBf16ItFallsBackToFp32) {
  setenv("EQUIDIFF_DISABLE_BF16", "1", 1);
  std::string log;
  Precision got;
  {
    testing::LogCapture capture;
    got = ResolvePrecision(Precision::kInt8);
    log = capture.text();
  }
  unsetenv("EQUIDIFF_DISABLE_BF16");
  EXPECT_EQ(got, Precision::kFp32);
  EXPECT_THAT(log, HasSubstr("using fp32"));
}

}  // namespace
}  // namespace equidiff
