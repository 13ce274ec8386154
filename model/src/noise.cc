#include "equidiff/noise.h"

#include <cmath>

namespace equidiff {
namespace {

constexpr uint64_t kGolden = 0x9E3779B97F4A7C15ull;

uint64_t SplitMix64(uint64_t x) {
  uint64_t z = x + kGolden;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

double Uniform(uint64_t key, uint64_t counter) {
  const uint64_t bits = SplitMix64(key + counter * kGolden);
  return (static_cast<double>(bits >> 11) + 0.5) * (1.0 / 9007199254740992.0);
}

}  // namespace

void IterationNormals(uint64_t seed, uint64_t sample_index, uint64_t iteration, float* out, int count) {
  const uint64_t key = SplitMix64(SplitMix64(seed) ^ sample_index);
  const uint64_t pairs = static_cast<uint64_t>(count / 2);
  for (uint64_t p = 0; p < pairs; ++p) {
    const uint64_t pair = iteration * pairs + p;
    const double u1 = Uniform(key, 2 * pair), u2 = Uniform(key, 2 * pair + 1);
    const double r = std::sqrt(-2.0 * std::log(u1));
    out[2 * p] = static_cast<float>(r * std::cos(2.0 * M_PI * u2));
    out[2 * p + 1] = static_cast<float>(r * std::sin(2.0 * M_PI * u2));
  }
}

}  // namespace equidiff
