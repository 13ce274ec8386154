#include "attention_kernels.h"

#include "cpu_dispatch.h"

namespace equidiff {
namespace {

// Eight floats as one GCC generic vector: each version below lowers it to its own registers
// (one ymm on AVX2 and AVX-512, two xmm on SSE2). Written out like this because the compiler's
// own vectoriser turned the plain loops into scalar code. aligned(4): loads need not be aligned.
typedef float V8 __attribute__((vector_size(32), aligned(4)));
// Only the always-inlined helpers take or return V8, so no call crosses the ABI GCC warns about.
#pragma GCC diagnostic ignored "-Wpsabi"

__attribute__((always_inline)) inline V8 Load(const float* p) { return *reinterpret_cast<const V8*>(p); }
__attribute__((always_inline)) inline void Store(float* p, V8 v) { *reinterpret_cast<V8*>(p) = v; }

// acc[t] += sum_i q[i] * rows[i * n + t], i = 0, 1, ... for the tokens t of one lane group.
__attribute__((always_inline)) inline V8 TokenLanes(const float* q, const float* rows, int g, int n, V8 acc) {
  for (int i = 0; i < g; ++i) acc += q[i] * Load(rows + static_cast<long>(i) * n);
  return acc;
}

__attribute__((always_inline)) inline float TokenScalar(const float* q, const float* rows, int g, int n, float acc) {
  for (int i = 0; i < g; ++i) acc += q[i] * rows[static_cast<long>(i) * n];
  return acc;
}

__attribute__((always_inline)) inline void HeadScoresBody(const HeadScoresArgs& a) {
  float self = 0;
  for (int i = 0; i < a.g; ++i) self += a.qx[i] * a.kx[i];
  for (int i = 0; i < a.g; ++i) self += a.qy[i] * a.ky[i];
  a.scores[0] = self * a.scale;
  // Token-major keys: every token's score is its own lane, summed over x components then y, by
  // channel. A token's lane depends only on n, so its sum has the same order in any batch.
  int j = 0;
  for (; j + 8 <= a.n; j += 8) {
    V8 acc = {};
    acc = TokenLanes(a.qx, a.tokens_kx + j, a.g, a.n, acc);
    acc = TokenLanes(a.qy, a.tokens_ky + j, a.g, a.n, acc);
    Store(a.scores + 1 + j, acc * a.scale);
  }
  for (; j < a.n; ++j) {
    float acc = TokenScalar(a.qx, a.tokens_kx + j, a.g, a.n, 0.0f);
    acc = TokenScalar(a.qy, a.tokens_ky + j, a.g, a.n, acc);
    a.scores[1 + j] = acc * a.scale;
  }
}

// Channels i .. i+7 (x and y) of the weighted sum, held in registers across every token.
__attribute__((always_inline)) inline void ValuesLanes(const HeadValuesArgs& a, int i) {
  V8 ax = a.weights[0] * Load(a.zx + i), ay = a.weights[0] * Load(a.zy + i);
  for (int j = 0; j < a.n; ++j) {
    const float* zx = a.tokens_z + static_cast<long>(2 * j) * a.ldz + i;
    ax += a.weights[1 + j] * Load(zx);
    ay += a.weights[1 + j] * Load(zx + a.ldz);
  }
  Store(a.outx + i, ax);
  Store(a.outy + i, ay);
}

__attribute__((always_inline)) inline void ValuesScalar(const HeadValuesArgs& a, int i) {
  float ax = a.weights[0] * a.zx[i], ay = a.weights[0] * a.zy[i];
  for (int j = 0; j < a.n; ++j) {
    const float* zx = a.tokens_z + static_cast<long>(2 * j) * a.ldz + i;
    ax += a.weights[1 + j] * zx[0];
    ay += a.weights[1 + j] * zx[a.ldz];
  }
  a.outx[i] = ax;
  a.outy[i] = ay;
}

__attribute__((always_inline)) inline void HeadValuesBody(const HeadValuesArgs& a) {
  int i = 0;
  for (; i + 8 <= a.g; i += 8) ValuesLanes(a, i);
  for (; i < a.g; ++i) ValuesScalar(a, i);
}

__attribute__((target("avx512f"))) void HeadScoresAvx512(const HeadScoresArgs& a) { HeadScoresBody(a); }
__attribute__((target("avx2,fma"))) void HeadScoresAvx2(const HeadScoresArgs& a) { HeadScoresBody(a); }
void HeadScoresBaseline(const HeadScoresArgs& a) { HeadScoresBody(a); }
__attribute__((target("avx512f"))) void HeadValuesAvx512(const HeadValuesArgs& a) { HeadValuesBody(a); }
__attribute__((target("avx2,fma"))) void HeadValuesAvx2(const HeadValuesArgs& a) { HeadValuesBody(a); }
void HeadValuesBaseline(const HeadValuesArgs& a) { HeadValuesBody(a); }

using ScoresFn = void (*)(const HeadScoresArgs&);
using ValuesFn = void (*)(const HeadValuesArgs&);

}  // namespace

void HeadScores(const HeadScoresArgs& a) {
  static const ScoresFn kernel = PickForCpu<ScoresFn>(HeadScoresAvx512, HeadScoresAvx2, HeadScoresBaseline);
  kernel(a);
}

void HeadValues(const HeadValuesArgs& a) {
  static const ValuesFn kernel = PickForCpu<ValuesFn>(HeadValuesAvx512, HeadValuesAvx2, HeadValuesBaseline);
  kernel(a);
}

}  // namespace equidiff
