// Denoiser throughput (sample-steps/s) against the machine's fp32 GEMM rate, measured in the
// same run, plus one 20-sample DDPM-200 scene end to end and peak memory. Every configuration
// runs in fp32 and, where the CPU has AVX512-BF16, right after it in bf16 (docs/precision.md),
// so the two rates of a line pair come from the same moment of a shared machine.
// usage: denoiser_bench WEIGHTS   (prints JSON lines, one per configuration and precision)
#include <sys/resource.h>

#include <chrono>
#include <cstdio>
#include <random>
#include <thread>

#include "Eigen/Core"
#include "equidiff/blas_threads.h"
#include "equidiff/engine.h"
#include "equidiff/kernel_isa.h"
#include "equidiff/precision.h"

using namespace equidiff;
using Clock = std::chrono::steady_clock;

static double Seconds(Clock::time_point a) { return std::chrono::duration<double>(Clock::now() - a).count(); }

static Scene MakeScene(std::mt19937& gen, int neighbours) {
  std::normal_distribution<double> n(0, 1);
  Scene s;
  for (int t = 0; t < 15; ++t) s.target.push_back({0.1 * n(gen), -28 + 2.0 * t});
  for (int j = 0; j < neighbours; ++j) {
    const double x = 3.7 * (j % 5 - 2), y = 45 * n(gen) / 3;
    s.neighbours.emplace_back();
    for (int t = 0; t < 15; ++t) s.neighbours.back().push_back({x, y - 28 + 2.0 * t});
  }
  return s;
}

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
  absl::StatusOr<std::unique_ptr<Engine>> bf16 = absl::UnavailableError("no AVX512-BF16");
  if (Bf16Available()) bf16 = Engine::Load(argv[1], {Precision::kBf16});
  if (bf16.ok() && (*bf16)->precision() == Precision::kBf16) engines.push_back(bf16->get());
  else std::fprintf(stderr, "bf16 not available here: fp32 rows only\n");
  const ModelConfig& cfg = (*engine)->config();
  const double peak = GemmPeak();
  std::printf("{\"gemm_peak_flops\": %.4g, \"kernel_isa\": \"%s\"}\n", peak, KernelIsaName(SelectedKernelIsa()));
  std::mt19937 gen(1);
  Schedule ddpm = DdpmSchedule(cfg);
  const double c = cfg.channels;
  const int cores = static_cast<int>(std::thread::hardware_concurrency());
  // Multiply-adds x 2 per sample-step: the GEMMs on the 2 columns of a row, plus attention.
  auto flops = [&](int neighbours) {
    return 2.0 * 2 * (c * cfg.input_rows() + cfg.blocks * 7 * c * c + cfg.future_len * c) +
           cfg.blocks * 2.0 * 2 * 2 * (1 + neighbours) * c;
  };
  for (int threads : {1, cores}) {
    for (int neighbours : {8, 32}) {
      for (int rows : {1, 20, 320, 1280}) {
        std::vector<SceneContext> ctx;
        for (int s = 0; s < (rows + 19) / 20; ++s) ctx.push_back(*(*engine)->Encode(MakeScene(gen, neighbours)));
        for (const Engine* e : engines) {
          const double rate = StepRate(*e, ctx, ddpm, rows, threads);
          std::printf("{\"precision\": \"%s\", \"threads\": %d, \"neighbours\": %d, \"rows\": %d, "
                      "\"sample_steps_per_s\": %.1f, \"flops_per_sample_step\": %.0f, \"fraction_of_gemm_peak\": %.3f}\n",
                      PrecisionName(e->precision()), threads, neighbours, rows, rate, flops(neighbours),
                      rate * flops(neighbours) / peak);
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
