// How many threads OpenBLAS may use for the products Eigen hands it (the encoder's GAT, memory
// tokens and load-time tables). Engine::FromFile sets one: those products are small, and after
// every call OpenBLAS's own threads spin (sched_yield) for a while, taking a core from the
// diffusion's step threads. Measured on a 2-core EPYC, one DDPM-200 call in flight, fp32: p99
// 143 ms with OpenBLAS's threads, 55 ms with one (p50 46 ms both). Process-wide, as in OpenBLAS.
#pragma once

namespace equidiff {

void SetBlasThreads(int threads);

}  // namespace equidiff
