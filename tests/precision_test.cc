// The bf16 path (docs/precision.md): the kernel against a double-precision sum of the same
// bf16-rounded inputs; bit-identical batching within bf16 (a row alone and anywhere in a
// 1280-row batch); bf16 close to fp32 on the shipped weights; the fp32 fallback and its log
// line; --precision refused when it is not fp32, bf16 or int8 (the int8 path: int8_test). Tests
// that need AVX512-BF16 skip, saying so, only where the CPU lacks it.
#include <sys/wait.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <random>

#include "equidiff/gemm_bf16.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "spdlog/spdlog.h"
#include "support/denoiser_rows.h"
#include "support/test_scenes.h"

namespace equidiff {
namespace {

using ::testing::HasSubstr;
using testing::Departure;
using testing::LoadShipped;
using testing::LogCapture;
using testing::MakeRows;
using testing::MeasureDeparture;
using testing::Rows;
using testing::RunDenoiser;
using testing::SameBits;

#define REQUIRE_BF16()                                                                                       \
  do {                                                                                                       \
    if (!CpuHasBf16()) GTEST_SKIP() << "this CPU has no AVX512-BF16: the bf16 kernel cannot run here";       \
    unsetenv("EQUIDIFF_DISABLE_BF16");                                                                       \
  } while (0)

// ---- the kernel ----

// C = W B computed in double from the bf16-rounded W and B, with sum |W B| per element: the
// kernel's products of bf16 values are exact in fp32, so it may differ only by fp32
// accumulation, at most k * 2^-24 * sum |terms| (two roundings per pair, k / 2 pairs).
struct Reference {
  Eigen::MatrixXd c, abs;
};

Reference RoundedProduct(const Eigen::MatrixXf& w, const Eigen::MatrixXf& b) {
  auto round = [](const Eigen::MatrixXf& m) {
    return m.unaryExpr([](float x) { return static_cast<double>(FromBf16(ToBf16(x))); }).eval();
  };
  const Eigen::MatrixXd wr = round(w), br = round(b);
  return {wr * br, wr.cwiseAbs() * br.cwiseAbs()};
}

TEST(GemmBf16Test, MatchesDoubleSumOfTheRoundedInputs) {
  REQUIRE_BF16();
  std::mt19937 gen(5);
  std::normal_distribution<float> n(0, 1);
  // The denoiser's shapes (lift 128 x 39, out 25 x 128, qkz 384 x 128) and odd edge cases.
  const int shapes[][3] = {{128, 39, 2}, {25, 128, 40}, {384, 128, 98}, {7, 3, 5}, {16, 1, 1}, {33, 64, 13}};
  for (const auto& s : shapes) {
    const int m = s[0], k = s[1], cols = s[2];
    const Eigen::MatrixXf w = Eigen::MatrixXf::NullaryExpr(m, k, [&] { return n(gen); });
    const Eigen::MatrixXf b = Eigen::MatrixXf::NullaryExpr(k, cols, [&] { return n(gen); });
    Eigen::MatrixXf c = Eigen::MatrixXf::Constant(m, cols, NAN);
    const PackedBf16 packed(w.data(), m, m, k);
    std::vector<uint32_t> scratch(GemmBf16ScratchSize(k));
    GemmBf16(packed, b.data(), k, c.data(), m, cols, scratch.data());
    const Reference ref = RoundedProduct(w, b);
    for (int j = 0; j < cols; ++j)
      for (int i = 0; i < m; ++i)
        ASSERT_LE(std::abs(c(i, j) - ref.c(i, j)), k * std::ldexp(1.0, -24) * ref.abs(i, j) + 1e-30)
            << m << " x " << k << " x " << cols << " at (" << i << ", " << j << ")";
  }
}

TEST(GemmBf16Test, AColumnsResultDoesNotDependOnItsPlaceOrTheProductsWidth) {
  REQUIRE_BF16();
  std::mt19937 gen(6);
  std::normal_distribution<float> n(0, 1);
  const int m = 384, k = 128, wide = 2560;  // qkz's shape; 1280 sample rows
  const Eigen::MatrixXf w = Eigen::MatrixXf::NullaryExpr(m, k, [&] { return n(gen); });
  const Eigen::MatrixXf b = Eigen::MatrixXf::NullaryExpr(k, wide, [&] { return n(gen); });
  const PackedBf16 packed(w.data(), m, m, k);
  std::vector<uint32_t> scratch(GemmBf16ScratchSize(k));
  Eigen::MatrixXf all(m, wide);
  GemmBf16(packed, b.data(), k, all.data(), m, wide, scratch.data());
  for (int j : {0, 1, 5, 6, 47, 48, 1001, wide - 1}) {
    Eigen::VectorXf alone(m);
    GemmBf16(packed, b.col(j).data(), k, alone.data(), m, 1, scratch.data());
    EXPECT_TRUE(SameBits(alone.data(), all.col(j).data(), m)) << "column " << j;
  }
}

// ---- the denoiser on the shipped weights ----

TEST(PrecisionTest, Bf16RowIsBitIdenticalAloneAndAnywhereInA1280RowBatch) {
  REQUIRE_BF16();
  auto engine = LoadShipped(Precision::kBf16);
  ASSERT_NE(engine, nullptr);
  ASSERT_EQ(engine->precision(), Precision::kBf16);
  Rows r = MakeRows(*engine, 1280, 11);
  const int dims = 2 * engine->config().future_len;
  for (int row : {0, 7, 333}) {
    Rows alone = r;
    std::swap(alone.y[0], alone.y[row]);  // the row alone: its own scene, step and input, batch of 1
    std::swap(alone.k[0], alone.k[row]);
    alone.ctx[0] = r.ctx[row / 20];
    RunDenoiser(*engine, alone, 1);
    for (int at : {0, 1, 639, 1279}) {
      Rows batch = r;
      RunDenoiser(*engine, batch, 1280, row, at);
      EXPECT_TRUE(SameBits(alone.eps[0].data(), batch.eps[row].data(), dims)) << "row " << row << " at " << at;
    }
  }
}

TEST(PrecisionTest, Bf16SamplesAreBitIdenticalAloneAndInMixedBatches) {
  REQUIRE_BF16();
  auto engine = LoadShipped(Precision::kBf16);
  ASSERT_NE(engine, nullptr);
  ASSERT_EQ(engine->precision(), Precision::kBf16);
  testing::ExpectSamplesBitIdenticalAloneAndInMixedBatches(*engine);
}

TEST(PrecisionTest, Bf16DiffusionStepDoesNotAllocate) {
  REQUIRE_BF16();
  auto engine = LoadShipped(Precision::kBf16);
  ASSERT_NE(engine, nullptr);
  ASSERT_EQ(engine->precision(), Precision::kBf16);
  EXPECT_EQ(testing::MallocsDuringDiffusionSteps(*engine), 0u);
}

// Tolerance: bf16 keeps 8 significant bits, a relative rounding of at most 2^-9 = 0.2 % per
// operand. Rounding both operands of a k = 128 dot product with random-signed errors gives about
// 2^-9 / sqrt(3) * sqrt(2) = 0.16 % of the terms' root sum of squares, and 18 products in
// sequence (lift, 4 x 4 per block, out) add up through the residual stream. Measured on these
// rows (MakeRows' fixed seed 21): 0.33 % relative RMS, 3.4 % of the output's RMS at the worst
// element with the 77,500-step weights shipped on 2026-12-22 (3.7 % with 66,000 and 54,500 steps,
// 0.33 % and 5.9 % with 48,500 steps,
// 0.32 % and 2.7 % with 42,500, 0.32 % and 3.1 % with 31,000, 0.36 % and 5.5 % with 25,000,
// 0.33 % and 2.6 % with stage 4; docs/precision.md). The worst element is one of 400 x 25 x 2
// and moves most from weights to weights. The bounds, 1.5 % and 8 %, leave a factor of about 4.5
// and 2 (1.35 for the 48,500-step weights); a wrong pair order, a lost k-pair or a mis-packed W
// is off by tens of per cent, far outside them. The printout names the worst element's row and
// the 99.9th percentile, to tell one outlying row from a spread-out error: run 15's weights (not
// shipped for this reason) cross the bound at 10.1 % in row 58 (step 31), with the 99.9th
// percentile at 2.5 % against 1.7-2.2 % for the weights before; row 58 was run 9's worst too.
// The worst element also prints per range of steps: on run 18's weights it is 6.9 % at steps 0-9,
// 3.4 % at 10-49 and 1.5 % at 50-199. At a small step the network must recover the noise from an
// input that is nearly the clean future (eps = (x_k - sqrt(abar) x_0) / sqrt(1 - abar), with
// sqrt(1 - abar) = 0.04 at step 3), so small input errors are amplified there, and these rows' N(0, 1)
// inputs are far from the smooth futures the sampler feeds at those steps.
TEST(PrecisionTest, Bf16DenoiserOutputIsCloseToFp32OnTheShippedWeights) {
  REQUIRE_BF16();
  auto fp32 = LoadShipped(Precision::kFp32);
  auto bf16 = LoadShipped(Precision::kBf16);
  ASSERT_TRUE(fp32 && bf16);
  ASSERT_EQ(bf16->precision(), Precision::kBf16);
  Rows a = MakeRows(*fp32, 400, 21), b = MakeRows(*bf16, 400, 21);  // the same rows; b's tokens in bf16
  ASSERT_NE(b.ctx[1].tokens_bf16, nullptr);
  RunDenoiser(*fp32, a, 400);
  RunDenoiser(*bf16, b, 400);
  const Departure d = MeasureDeparture(a, b);
  std::printf("bf16 vs fp32 eps: relative RMS %.4f, worst element %.4f of the output's RMS (row %zu, step %d), "
              "99.9th percentile %.4f; worst at steps 0-9 / 10-49 / 50-199: %.4f / %.4f / %.4f\n", d.relative_rms,
              d.worst, d.worst_row, a.k[d.worst_row], d.p999, d.worst_by_step[0], d.worst_by_step[1],
              d.worst_by_step[2]);
  const double rel = d.relative_rms, worst_rel = d.worst;
  EXPECT_GT(rel, 0.0);  // it really ran in bf16
  EXPECT_LT(rel, 0.015);
  EXPECT_LT(worst_rel, 0.08);
}

// A bf16 engine's contexts carry their memory tokens in bf16 and its attention products use them:
// with the tokens taken away (fp32 attention products) every row whose scene has neighbours comes
// out different, a row without neighbours (no tokens) the same; both stay close to fp32.
TEST(PrecisionTest, Bf16EngineRunsTheAttentionProductsOnItsBf16Tokens) {
  REQUIRE_BF16();
  auto fp32 = LoadShipped(Precision::kFp32);
  auto bf16 = LoadShipped(Precision::kBf16);
  ASSERT_TRUE(fp32 && bf16);
  const int count = 240;  // 12 scenes of 0 .. 11 neighbours
  Rows ref = MakeRows(*fp32, count, 5), with = MakeRows(*bf16, count, 5), without = with;
  for (size_t s = 0; s < with.ctx.size(); ++s) {
    EXPECT_EQ(ref.ctx[s].tokens_bf16, nullptr) << "an fp32 engine packs nothing";
    if (with.ctx[s].num_neighbours == 0) {
      EXPECT_EQ(with.ctx[s].tokens_bf16, nullptr);
      continue;
    }
    ASSERT_NE(with.ctx[s].tokens_bf16, nullptr) << "scene " << s;
    EXPECT_EQ(with.ctx[s].tokens_bf16->keys.size(), with.ctx[s].mem_kt.size() * bf16->config().heads * 2);
    without.ctx[s].tokens_bf16.reset();
  }
  RunDenoiser(*fp32, ref, count);
  RunDenoiser(*bf16, with, count);
  RunDenoiser(*bf16, without, count);
  const int dims = 2 * bf16->config().future_len;
  double worst = 0, ref2 = 0;
  for (int i = 0; i < count; ++i) {
    const bool has_tokens = with.ctx[i / 20].num_neighbours > 0;
    EXPECT_EQ(SameBits(with.eps[i].data(), without.eps[i].data(), dims), !has_tokens) << "row " << i;
    for (int t = 0; t < dims; ++t) {
      worst = std::max<double>(worst, std::abs(with.eps[i][t] - ref.eps[i][t]));
      ref2 += double(ref.eps[i][t]) * ref.eps[i][t];
    }
  }
  EXPECT_LT(worst / std::sqrt(ref2 / (count * dims)), 0.08);
}

// ---- fallback and flags ----

TEST(PrecisionTest, Bf16FallsBackToFp32WithOneLogLineWhenDisabled) {
  setenv("EQUIDIFF_DISABLE_BF16", "1", 1);
  std::string log;
  std::unique_ptr<Engine> fallback;
  {
    LogCapture capture;
    fallback = LoadShipped(Precision::kBf16);
    log = capture.text();
  }
  unsetenv("EQUIDIFF_DISABLE_BF16");
  ASSERT_NE(fallback, nullptr);
  EXPECT_EQ(fallback->precision(), Precision::kFp32);
  EXPECT_EQ(fallback->bf16_weights(), nullptr);
  EXPECT_THAT(log, HasSubstr("bf16 requested"));
  EXPECT_THAT(log, HasSubstr("using fp32"));
  EXPECT_EQ(std::count(log.begin(), log.end(), '\n'), 1) << log;
  // The fallback is the fp32 engine: the same bits.
  auto fp32 = LoadShipped(Precision::kFp32);
  ASSERT_NE(fp32, nullptr);
  Rows a = MakeRows(*fp32, 40, 31), b = a;
  RunDenoiser(*fp32, a, 40);
  RunDenoiser(*fallback, b, 40);
  for (size_t i = 0; i < a.eps.size(); ++i) EXPECT_TRUE(SameBits(a.eps[i].data(), b.eps[i].data(), a.eps[i].size()));
}

TEST(PrecisionTest, Fp32EngineLogsNothingAndRequestedPrecisionIsKept) {
  LogCapture capture;
  auto fp32 = LoadShipped(Precision::kFp32);
  ASSERT_NE(fp32, nullptr);
  EXPECT_EQ(fp32->precision(), Precision::kFp32);
  EXPECT_EQ(capture.text(), "");
  if (Bf16Available()) EXPECT_EQ(ResolvePrecision(Precision::kBf16), Precision::kBf16);
  else EXPECT_EQ(ResolvePrecision(Precision::kBf16), Precision::kFp32);
}

TEST(PrecisionTest, ParsesOnlyFp32Bf16AndInt8) {
  EXPECT_EQ(*ParsePrecision("fp32"), Precision::kFp32);
  EXPECT_EQ(*ParsePrecision("bf16"), Precision::kBf16);
  EXPECT_EQ(*ParsePrecision("int8"), Precision::kInt8);
  for (const char* bad : {"", "fp16", "BF16", "bf16 ", "float", "INT8", "i8"}) {
    auto p = ParsePrecision(bad);
    ASSERT_FALSE(p.ok()) << bad;
    EXPECT_EQ(p.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(std::string(p.status().message()), HasSubstr("expected fp32, bf16 or int8"));
  }
  EXPECT_STREQ(PrecisionName(Precision::kBf16), "bf16");
  EXPECT_STREQ(PrecisionName(Precision::kInt8), "int8");
  EXPECT_EQ(AbslUnparseFlag(Precision::kFp32), "fp32");
}

// Runs `command` (stderr into stdout); returns the exit status and sets *out.
int Shell(const std::string& command, std::string* out) {
  FILE* f = popen((command + " 2>&1").c_str(), "r");
  if (f == nullptr) return -1;
  char buf[4096];
  size_t got;
  while ((got = fread(buf, 1, sizeof buf, f)) > 0) out->append(buf, got);
  const int status = pclose(f);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

TEST(PrecisionTest, ToolsRefuseAnInvalidPrecisionNamingTheFlag) {
  for (const char* bin : {EQUIDIFF_SERVER_BIN, EQUIDIFF_EVAL_BIN}) {
    std::string out;
    const int rc = Shell(std::string(bin) + " --precision=fp16", &out);
    EXPECT_NE(rc, 0) << bin;
    EXPECT_THAT(out, HasSubstr("'precision'")) << bin;
    EXPECT_THAT(out, HasSubstr("expected fp32, bf16 or int8")) << bin;
  }
}

}  // namespace
}  // namespace equidiff
