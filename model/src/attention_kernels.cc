#include "attention_kernels.h"

#include "cpu_dispatch.h"
#include "v8.h"

namespace equidiff {
namespace {

// acc[t] += sum_i q[i] * rows[i * n + t], i = 0, 1, ... for the tokens t of one lane group.
__attribute__((always_inline)) inline V8 TokenLanes(const float* q, const float* rows, int g, int n, V8 acc) {
  for (int i = 0; i < g; ++i) acc += q[i] * Load8(rows + static_cast<long>(i) * n);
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
    Store8(a.scores + 1 + j, acc * a.scale);
  }
  for (; j < a.n; ++j) {
    float acc = TokenScalar(a.qx, a.tokens_kx + j, a.g, a.n, 0.0f);
    acc = TokenScalar(a.qy, a.tokens_ky + j, a.g, a.n, acc);
    a.scores[1 + j] = acc * a.scale;
  }
}

// Channels i .. i+7 (x and y) of the weighted sum, held in registers across every token.
__attribute__((always_inline)) inline void ValuesLanes(const HeadValuesArgs& a, int i) {
  V8 ax = a.weights[0] * Load8(a.zx + i), ay = a.weights[0] * Load8(a.zy + i);
  for (int j = 0; j < a.n; ++j) {
    const float* zx = a.tokens_z + static_cast<long>(2 * j) * a.ldz + i;
    ax += a.weights[1 + j] * Load8(zx);
    ay += a.weights[1 + j] * Load8(zx + a.ldz);
  }
  Store8(a.outx + i, ax);
  Store8(a.outy + i, ay);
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

}  // namespace

EQUIDIFF_DISPATCHED_KERNEL(HeadScores, HeadScoresArgs, HeadScoresBody)
EQUIDIFF_DISPATCHED_KERNEL(HeadValues, HeadValuesArgs, HeadValuesBody)

}  // namespace equidiff
