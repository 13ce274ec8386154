// Shared by the reduced-precision tests (precision_test for bf16, int8_test): rows of the
// denoiser on the shipped weights, one Denoiser call over them, how far one precision's output
// departs from another's, the batching and allocation checks every precision must pass, and a
// capture of spdlog's default logger.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstring>
#include <memory>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "equidiff/denoiser.h"
#include "equidiff/diffusion_batch.h"
#include "equidiff/engine.h"
#include "gtest/gtest.h"
#include "spdlog/sinks/ostream_sink.h"
#include "spdlog/spdlog.h"
#include "support/malloc_counter.h"
#include "support/test_scenes.h"

namespace equidiff::testing {

// The test target defines EQUIDIFF_SHIPPED_WEIGHTS.
inline std::unique_ptr<Engine> LoadShipped(Precision p) {
  auto engine = Engine::Load(EQUIDIFF_SHIPPED_WEIGHTS, {p});
  EXPECT_TRUE(engine.ok()) << engine.status();
  return engine.ok() ? std::move(*engine) : nullptr;
}

inline bool SameBits(const float* a, const float* b, int n) { return std::memcmp(a, b, sizeof(float) * n) == 0; }

struct Rows {
  std::vector<SceneContext> ctx;
  std::vector<std::vector<float>> y, eps;
  std::vector<int> k;
};

// `count` rows over 20-row scenes, N(0, 1) inputs (what x_k is at large k), steps spread over 0..199.
inline Rows MakeRows(const Engine& engine, int count, unsigned seed) {
  std::mt19937 gen(seed);
  std::normal_distribution<float> n(0, 1);
  Rows r;
  const int dims = 2 * engine.config().future_len;
  for (int s = 0; s < (count + 19) / 20; ++s) r.ctx.push_back(*engine.Encode(RandomScene(gen, s % 12)));
  for (int i = 0; i < count; ++i) {
    r.y.emplace_back(dims);
    for (float& v : r.y.back()) v = n(gen);
    r.eps.emplace_back(dims, NAN);
    r.k.push_back(static_cast<int>(gen() % engine.config().diffusion_steps));
  }
  return r;
}

// Runs rows [0, count) of `r` through one Denoiser call, row `at` of the batch being row `row`.
inline void RunDenoiser(const Engine& engine, Rows& r, int count, int row = -1, int at = -1) {
  std::vector<DenoiseRow> rows;
  for (int i = 0; i < count; ++i) rows.push_back({&r.ctx[i / 20], r.k[i], r.y[i].data(), r.eps[i].data()});
  if (at >= 0) std::swap(rows[at], rows[row]);
  Denoiser d(engine.params(), count, engine.bf16_weights());
  d.Run(rows.data(), count);
}

// How far `got` departs from `ref` (the same rows), relative to the output's RMS.
struct Departure {
  double relative_rms = 0, worst = 0, p999 = 0;
  size_t worst_row = 0;
  double worst_by_step[3] = {0, 0, 0};  // steps 0-9, 10-49, 50-199
};

inline Departure MeasureDeparture(const Rows& ref, const Rows& got) {
  Departure out;
  double diff2 = 0, ref2 = 0, worst = 0;
  std::vector<double> abs_diffs;
  for (size_t i = 0; i < ref.eps.size(); ++i)
    for (size_t t = 0; t < ref.eps[i].size(); ++t) {
      const double d = std::abs(double(got.eps[i][t]) - ref.eps[i][t]);
      diff2 += d * d;
      ref2 += double(ref.eps[i][t]) * ref.eps[i][t];
      if (d > worst) worst = d, out.worst_row = i;
      double& bucket = out.worst_by_step[ref.k[i] < 10 ? 0 : ref.k[i] < 50 ? 1 : 2];
      bucket = std::max(bucket, d);
      abs_diffs.push_back(d);
    }
  const double rms = std::sqrt(ref2 / abs_diffs.size());
  std::sort(abs_diffs.begin(), abs_diffs.end());
  out.relative_rms = std::sqrt(diff2 / ref2);
  out.worst = worst / rms;
  out.p999 = abs_diffs[static_cast<size_t>(0.999 * (abs_diffs.size() - 1))] / rms;
  for (double& b : out.worst_by_step) b /= rms;
  return out;
}

// Whole samples of five scenes, DDIM of several step counts, alone, with 7 or 64 rows in flight
// and on 2 threads: the same bits.
inline void ExpectSamplesBitIdenticalAloneAndInMixedBatches(const Engine& engine) {
  std::mt19937 gen(3);
  std::vector<SampleJob> jobs;
  for (int j = 0; j < 5; ++j) {
    SampleJob job;
    job.scene = RandomScene(gen, 2 * j, {50.0 * j, 10.0 * j});
    job.num_samples = 3 + j;
    job.seed = 40 + j;
    job.sampler = j % 2 ? SamplerSpec{SamplerKind::kDdim, 10 + 5 * j} : SamplerSpec{SamplerKind::kDdim, 50};
    jobs.push_back(job);
  }
  auto mixed = engine.Run(jobs, 7), wide = engine.Run(jobs, 64), threaded = engine.Run(jobs, 64, 2);
  ASSERT_TRUE(mixed.ok() && wide.ok() && threaded.ok());
  for (size_t j = 0; j < jobs.size(); ++j) {
    auto alone = engine.Run({jobs[j]}, 1);
    ASSERT_TRUE(alone.ok());
    for (size_t s = 0; s < (*alone)[0].samples.size(); ++s)
      for (const auto* other : {&*mixed, &*wide, &*threaded}) {
        const auto& a = (*alone)[0].samples[s];
        const auto& b = (*other)[j].samples[s];
        ASSERT_EQ(0, std::memcmp(a.data(), b.data(), sizeof(Point) * a.size())) << "job " << j << " sample " << s;
      }
  }
}

// mallocs during the steps after the first of a 60-row DDIM-20 batch at the engine's precision
// (the test target links with -Wl,--wrap=malloc).
inline size_t MallocsDuringDiffusionSteps(const Engine& engine) {
  std::mt19937 gen(9);
  auto ctx = engine.Encode(RandomScene(gen, 6));
  EXPECT_TRUE(ctx.ok());
  Schedule ddim = *DdimSchedule(engine.config(), 20);
  DiffusionBatch batch(engine.params(), 60, 2, engine.bf16_weights());
  for (int i = 0; i < 60; ++i) batch.Add({&*ctx, &ddim, 1, static_cast<uint64_t>(i), nullptr, 0});
  batch.Step();
  const size_t mallocs = MallocsDuring([&] {
    for (int i = 1; i < ddim.iterations(); ++i) batch.Step();
  });
  EXPECT_EQ(batch.finished().size(), 60u);
  return mallocs;
}

// Captures what spdlog's default logger writes while alive.
class LogCapture {
 public:
  LogCapture() : previous_(spdlog::default_logger()) {
    spdlog::set_default_logger(
        std::make_shared<spdlog::logger>("capture", std::make_shared<spdlog::sinks::ostream_sink_mt>(out_)));
  }
  ~LogCapture() { spdlog::set_default_logger(previous_); }
  std::string text() const { return out_.str(); }

 private:
  std::ostringstream out_;
  std::shared_ptr<spdlog::logger> previous_;
};

}  // namespace equidiff::testing
