// Eight floats as one GCC generic vector, for the kernels built once per instruction set
// (cpu_dispatch.h): each version lowers it to its own registers (one ymm on AVX2 and AVX-512, two
// xmm on SSE2). Used because the compiler's own vectoriser left these loops scalar. Only
// always-inlined helpers take or return V8, so no call crosses the ABI GCC warns about.
#pragma once

#pragma GCC diagnostic ignored "-Wpsabi"

namespace equidiff {

typedef float V8 __attribute__((vector_size(32), aligned(4)));  // aligned(4): loads need not be aligned

__attribute__((always_inline)) inline V8 Load8(const float* p) { return *reinterpret_cast<const V8*>(p); }
__attribute__((always_inline)) inline void Store8(float* p, V8 v) { *reinterpret_cast<V8*>(p) = v; }

}  // namespace equidiff
