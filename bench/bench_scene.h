// The synthetic scene the denoiser benchmarks step: a target driving straight at 10 m/s with
// `neighbours` vehicles in five lanes around it, their offsets drawn from `gen`.
#pragma once

#include <random>

#include "equidiff/scene.h"

namespace equidiff::bench {

inline Scene MakeScene(std::mt19937& gen, int neighbours) {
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

}  // namespace equidiff::bench
