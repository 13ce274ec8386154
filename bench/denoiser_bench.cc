// Denoiser throughput (sample-steps/s) against the machine's fp32 GEMM rate, measured in the
// same run, plus one 20-sample DDPM-200 scene end to end and peak memory. Every configuration
// runs in fp32 and, where the CPU has AVX512-BF16, right after it in bf16, and in int8 where it
// also has AVX512-VNNI (docs/precision.md), so the rates of a configuration come from the same
// moment of a shared machine.
// usage: denoiser_bench WEIGHTS   (prints JSON lines, one per configuration and precision)
#include <immintrin.h>
#include <sys/resource.h>

#include <chrono>
#include <cstdio>
#include <random>
#include <thread>

#include "Eigen/Core"
#include "equidiff/blas_threads.h"
#include "bench_scene.h"
#include "equidiff/engine.h"
#include "equidiff/kernel_isa.h"
#include "equidiff/precision.h"

using namespace equidiff;
using equidiff::bench::MakeScene;

// The FMA-peak helpers pass vectors by value between functions of one target: no ABI is crossed.
#pragma GCC diagnostic ignored "-Wpsabi"
using Clock = std::chrono::steady_clock;

static double Seconds(Clock::time_point a) { return std::chrono::duration<double>(Clock::now() - a).count(); }

// Best-of-three fp32 GEMM rate of OpenBLAS on a large square product (all threads; the engine
// keeps OpenBLAS at one thread otherwise).
static double GemmPeak() {
  SetBlasThreads(static_cast<int>(std::thread::hardware_concurrency()));
  struct Restore {
    ~Restore() { SetBlasThreads(1); }
  } restore;
  const int n = 1536;
  Eigen::MatrixXf a = Eigen::MatrixXf::Random(n, n), b = Eigen::MatrixXf::Random(n, n), c(n, n);
  c.noalias() = a * b;
  double best = 0;
  for (int r = 0; r < 3; ++r) {
    auto t0 = Clock::now();
    c.noalias() = a * b;
    best = std::max(best, 2.0 * n * n * n / Seconds(t0));
  }
  return best;
}

// The CPU's fp32 multiply-add ceiling at the instruction set the kernels run: 12 independent
// chains of fused multiply-adds on registers only, on every thread at once, best of three. It is
// the yardstick OpenBLAS cannot be where OpenBLAS lacks kernels for the CPU (Debian 12's 0.3.21
// runs its Haswell, AVX2, kernels on AMD Zen 4/5, half their AVX-512 rate).
template <typename V, V (*Fma)(V, V, V), V (*Set1)(float)>
__attribute__((always_inline)) inline float FmaChains(long iters) {
  V acc[12];
  for (int i = 0; i < 12; ++i) acc[i] = Set1(1.0f + 1e-3f * i);
  const V m = Set1(0.999999f), a = Set1(1e-7f);
  for (long it = 0; it < iters; ++it)
    for (int i = 0; i < 12; ++i) acc[i] = Fma(acc[i], m, a);
  float out = 0;
  for (int i = 0; i < 12; ++i) out += reinterpret_cast<float*>(&acc[i])[0];
  return out;
}
__attribute__((target("avx512f"))) static __m512 Fma512(__m512 a, __m512 b, __m512 c) { return _mm512_fmadd_ps(a, b, c); }
__attribute__((target("avx512f"))) static __m512 Set512(float x) { return _mm512_set1_ps(x); }
__attribute__((target("avx2,fma"))) static __m256 Fma256(__m256 a, __m256 b, __m256 c) { return _mm256_fmadd_ps(a, b, c); }
__attribute__((target("avx2,fma"))) static __m256 Set256(float x) { return _mm256_set1_ps(x); }
__attribute__((target("avx512f"))) static float Chains512(long iters) { return FmaChains<__m512, Fma512, Set512>(iters); }
__attribute__((target("avx2,fma"))) static float Chains256(long iters) { return FmaChains<__m256, Fma256, Set256>(iters); }

volatile float g_fma_sink;

static double FmaPeak(int threads) {
  const KernelIsa isa = SelectedKernelIsa();
  if (isa == KernelIsa::kBaseline) return 0;
  const int lanes = isa == KernelIsa::kAvx512 ? 16 : 8;
  const long iters = 20'000'000;
  double best = 0;
  for (int r = 0; r < 3; ++r) {
    std::vector<std::thread> pool;
    std::vector<float> sink(threads);
    auto t0 = Clock::now();
    for (int t = 0; t < threads; ++t)
      pool.emplace_back([&, t] { sink[t] = isa == KernelIsa::kAvx512 ? Chains512(iters) : Chains256(iters); });
    for (auto& th : pool) th.join();
    best = std::max(best, 2.0 * lanes * 12 * iters * threads / Seconds(t0));
    for (float v : sink) g_fma_sink = v;  // a volatile store keeps the chains' results alive
  }
  return best;
}

// Sample-steps per second of one DiffusionBatch::Step over `rows` rows (20 per scene).
static double StepRate(const Engine& e, const std::vector<SceneContext>& ctx, const Schedule& ddpm, int rows,
                       int threads) {
  DiffusionBatch batch(e.params(), rows, threads, e.bf16_weights());
  for (int r = 0; r < rows; ++r) batch.Add({&ctx[r / 20], &ddpm, 1, static_cast<uint64_t>(r), nullptr, 0});
  batch.Step();  // warm-up
  int steps = 0;
  auto t0 = Clock::now();
  while (steps < 150 && (steps < 3 || Seconds(t0) < 1.0)) {
    batch.Step();
    ++steps;
  }
  return rows * steps / Seconds(t0);
}

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: %s WEIGHTS\n", argv[0]);
    return 2;
  }
  auto engine = Engine::Load(argv[1]);
  if (!engine.ok()) {
    std::fprintf(stderr, "%s\n", std::string(engine.status().message()).c_str());
    return 1;
  }
  std::vector<const Engine*> engines = {engine->get()};
  // Asked only where it can run: the fallback's warning would land on stdout among the JSON lines.
  std::vector<std::unique_ptr<Engine>> reduced;  // bf16 and int8 engines, where this CPU runs them
  for (auto [p, available] :
       {std::pair{Precision::kBf16, Bf16Available()}, std::pair{Precision::kInt8, Int8Available()}}) {
    absl::StatusOr<std::unique_ptr<Engine>> e = absl::UnavailableError("not on this CPU");
    if (available) e = Engine::Load(argv[1], {p});
    if (e.ok() && (*e)->precision() == p) {
      engines.push_back(e->get());
      reduced.push_back(std::move(*e));
    } else {
      std::fprintf(stderr, "%s not available here: no %s rows\n", PrecisionName(p), PrecisionName(p));
    }
  }
  const ModelConfig& cfg = (*engine)->config();
  const double peak = GemmPeak();
  const int cores = static_cast<int>(std::thread::hardware_concurrency());
  const double fma_peak = FmaPeak(cores);
  std::printf("{\"gemm_peak_flops\": %.4g, \"fma_peak_flops\": %.4g, \"kernel_isa\": \"%s\"}\n", peak, fma_peak,
              KernelIsaName(SelectedKernelIsa()));
  std::mt19937 gen(1);
  Schedule ddpm = DdpmSchedule(cfg);
  const double c = cfg.channels;
  // Multiply-adds x 2 per sample-step: the GEMMs on the 2 columns of a row, plus attention.
  auto flops = [&](int neighbours) {
    return 2.0 * 2 * (c * cfg.input_rows() + cfg.blocks * 7 * c * c + cfg.future_len * c) +
           cfg.blocks * 2.0 * 2 * 2 * (1 + neighbours) * c;
  };
  for (int threads : {1, cores}) {
    for (int neighbours : {8, 32}) {
      for (int rows : {1, 20, 320, 1280}) {
        std::vector<Scene> scenes;
        for (int s = 0; s < (rows + 19) / 20; ++s) scenes.push_back(MakeScene(gen, neighbours));
        for (const Engine* e : engines) {
          // Each engine encodes the scenes itself: a bf16 engine's contexts carry bf16 tokens.
          std::vector<SceneContext> ctx;
          for (const Scene& s : scenes) ctx.push_back(*e->Encode(s));
          const double rate = StepRate(*e, ctx, ddpm, rows, threads);
          std::printf("{\"precision\": \"%s\", \"threads\": %d, \"neighbours\": %d, \"rows\": %d, "
                      "\"sample_steps_per_s\": %.1f, \"flops_per_sample_step\": %.0f, \"fraction_of_gemm_peak\": %.3f, "
                      "\"fraction_of_fma_peak\": %.3f}\n",
                      PrecisionName(e->precision()), threads, neighbours, rows, rate, flops(neighbours),
                      rate * flops(neighbours) / peak, fma_peak > 0 ? rate * flops(neighbours) / fma_peak : 0.0);
          std::fflush(stdout);
        }
      }
    }
  }
  SampleJob job{MakeScene(gen, 8), 20, 7, {}};
  bool ok = true;
  for (const Engine* e : engines) {
    (void)e->Run({job}, 20);
    auto t0 = Clock::now();
    ok = e->Run({job}, 20).ok() && ok;
    const double ms = Seconds(t0) * 1e3;
    t0 = Clock::now();
    (void)e->Run({job}, 20, cores);
    const double ms_threads = Seconds(t0) * 1e3;
    rusage ru{};
    getrusage(RUSAGE_SELF, &ru);
    std::printf("{\"precision\": \"%s\", \"end_to_end_20_samples_ddpm200_ms\": %.1f, \"end_to_end_threads_ms\": %.1f, "
                "\"threads\": %d, \"peak_rss_mib\": %.1f}\n", PrecisionName(e->precision()), ms, ms_threads, cores,
                ru.ru_maxrss / 1024.0);
  }
  return ok ? 0 : 1;
}
