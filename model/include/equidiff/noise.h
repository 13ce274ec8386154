// Counter-based Gaussian noise, bit-identical to training/equidiff/noise.py: draw n of the
// stream keyed by (seed, sample index) is a pure function of (seed, sample, n), so a sample's
// noise does not depend on batching, threads or which implementation runs it.
#pragma once

#include <cstdint>

namespace equidiff {

// Writes `count` (even) standard normals for sampler iteration `iteration` (0 = initial x_K).
void IterationNormals(uint64_t seed, uint64_t sample_index, uint64_t iteration, float* out, int count);

}  // namespace equidiff
