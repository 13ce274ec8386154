// The fixed-order fp32 product (equidiff/gemm.h) alone, at the denoiser's shapes, on one thread:
// GFLOP/s of the instruction-set version the CPU gets (EQUIDIFF_KERNELS=avx2|baseline lowers it),
// best of three half-second runs per shape.
// usage: gemm_bench   (prints one JSON line per shape)
#include <chrono>
#include <cstdio>
#include <random>
#include <vector>

#include "equidiff/gemm.h"
#include "equidiff/kernel_isa.h"

using Clock = std::chrono::steady_clock;

namespace {

struct Shape {
  const char* what;
  int m, k, n;
};

double Rate(const Shape& s) {
  std::mt19937 gen(1);
  std::uniform_real_distribution<float> u(-1, 1);
  std::vector<float> a(static_cast<size_t>(s.m) * s.k), b(static_cast<size_t>(s.k) * s.n), c(static_cast<size_t>(s.m) * s.n);
  for (float& x : a) x = u(gen);
  for (float& x : b) x = u(gen);
  auto run = [&] { equidiff::Gemm(a.data(), s.m, b.data(), s.k, c.data(), s.m, s.m, s.k, s.n); };
  for (int i = 0; i < 50; ++i) run();
  double best = 0;
  for (int r = 0; r < 3; ++r) {
    long calls = 0;
    const auto t0 = Clock::now();
    double seconds = 0;
    while (seconds < 0.5) {
      for (int i = 0; i < 50; ++i) run();
      calls += 50;
      seconds = std::chrono::duration<double>(Clock::now() - t0).count();
    }
    best = std::max(best, 2.0 * s.m * s.k * s.n * calls / seconds);
  }
  return best;
}

}  // namespace

int main() {
  // C = 128 channels: a 20-sample scene is 40 columns, split over two step threads 20 each.
  const Shape shapes[] = {{"w_qkz, one 10-row part", 384, 128, 20}, {"w_qkz, 20 rows", 384, 128, 40},
                          {"w_o / w_2, one 10-row part", 128, 128, 20}, {"w_1u, 320 rows", 256, 128, 640},
                          {"output map, 20 rows", 25, 128, 40}};
  for (const Shape& s : shapes)
    std::printf("{\"kernel_isa\": \"%s\", \"shape\": \"%s\", \"m\": %d, \"k\": %d, \"n\": %d, \"gflops\": %.1f}\n",
                equidiff::KernelIsaName(equidiff::SelectedKernelIsa()), s.what, s.m, s.k, s.n, Rate(s) / 1e9);
}
