// Steps one DiffusionBatch configuration for a fixed time, for a profiler to sample (`perf record
// ./build/bench/step_profile ...`): denoiser_bench runs every configuration in turn, which mixes
// them in a profile. Prints the rate it reached.
// usage: step_profile WEIGHTS [rows=1280] [neighbours=32] [fp32|bf16|int8] [threads=1] [seconds=10]
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <string>

#include "bench_scene.h"
#include "equidiff/engine.h"
#include "equidiff/precision.h"

using namespace equidiff;
using equidiff::bench::MakeScene;
using Clock = std::chrono::steady_clock;

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: %s WEIGHTS [rows] [neighbours] [fp32|bf16|int8] [threads] [seconds]\n", argv[0]);
    return 2;
  }
  const int rows = argc > 2 ? std::atoi(argv[2]) : 1280, neighbours = argc > 3 ? std::atoi(argv[3]) : 32;
  auto precision = ParsePrecision(argc > 4 ? argv[4] : "fp32");
  if (!precision.ok()) {
    std::fprintf(stderr, "%s\n", std::string(precision.status().message()).c_str());
    return 2;
  }
  const int threads = argc > 5 ? std::atoi(argv[5]) : 1;
  const double seconds = argc > 6 ? std::atof(argv[6]) : 10;
  auto engine = Engine::Load(argv[1], {*precision});
  if (!engine.ok()) {
    std::fprintf(stderr, "%s\n", std::string(engine.status().message()).c_str());
    return 1;
  }
  const Engine& e = **engine;
  std::mt19937 gen(1);
  std::vector<SceneContext> ctx;
  for (int s = 0; s < (rows + 19) / 20; ++s) ctx.push_back(*e.Encode(MakeScene(gen, neighbours)));
  const Schedule ddpm = DdpmSchedule(e.config());
  long steps = 0;
  const auto t0 = Clock::now();
  double elapsed = 0;
  while (elapsed < seconds) {
    // A fresh batch every 150 steps, as denoiser_bench times them: its rows never finish.
    DiffusionBatch batch(e.params(), rows, threads, e.bf16_weights());
    for (int r = 0; r < rows; ++r) batch.Add({&ctx[r / 20], &ddpm, 1, static_cast<uint64_t>(r), nullptr, 0});
    for (int i = 0; i < 150 && elapsed < seconds; ++i, ++steps) {
      batch.Step();
      elapsed = std::chrono::duration<double>(Clock::now() - t0).count();
    }
  }
  std::printf("%s, %d rows, %d neighbours, %d threads: %.0f sample-steps/s over %.1f s\n", PrecisionName(e.precision()),
              rows, neighbours, threads, rows * steps / elapsed, elapsed);
  return 0;
}
