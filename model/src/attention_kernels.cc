#include "attention_kernels.h"

#include "cpu_dispatch.h"
#include "v8.h"

namespace equidiff {
namespace {

// Four partial sums, combined in one fixed order: a single accumulator made every score a chain
// of 2g dependent multiply-adds (latency bound: the scores were the denoiser's largest cost after
// the products). Partial sum p takes the channels i = p (mod 4); so a token's sum has the same
// order in any batch, as before.
constexpr int kPartials = 4;

// Tokens t of one lane group: sum over i of q[i] * rows[i * n + t], into the partials.
__attribute__((always_inline)) inline void TokenLanes(const float* q, const float* rows, int g, int n, V8* acc) {
  int i = 0;
  for (; i + kPartials <= g; i += kPartials)
    for (int p = 0; p < kPartials; ++p) acc[p] += q[i + p] * Load8(rows + static_cast<long>(i + p) * n);
  for (; i < g; ++i) acc[i % kPartials] += q[i] * Load8(rows + static_cast<long>(i) * n);
}

__attribute__((always_inline)) inline void TokenScalar(const float* q, const float* rows, int g, int n, float* acc) {
  for (int i = 0; i < g; ++i) acc[i % kPartials] += q[i] * rows[static_cast<long>(i) * n];
}

// <q, k> over g channels: lanes of 8 channels into four vector partials, the rest scalar.
__attribute__((always_inline)) inline void SelfDot(const float* q, const float* k, int g, V8* acc, float* tail) {
  int i = 0;
  for (; i + 8 * kPartials <= g; i += 8 * kPartials)
    for (int p = 0; p < kPartials; ++p) acc[p] += Load8(q + i + 8 * p) * Load8(k + i + 8 * p);
  for (int p = 0; i + 8 <= g; i += 8, ++p) acc[p] += Load8(q + i) * Load8(k + i);
  for (; i < g; ++i) *tail += q[i] * k[i];
}

__attribute__((always_inline)) inline float Lanes(V8 v) {
  return ((v[0] + v[1]) + (v[2] + v[3])) + ((v[4] + v[5]) + (v[6] + v[7]));
}

__attribute__((always_inline)) inline void HeadScoresBody(const HeadScoresArgs& a) {
  V8 self[kPartials] = {};
  float self_tail = 0;
  SelfDot(a.qx, a.kx, a.g, self, &self_tail);
  SelfDot(a.qy, a.ky, a.g, self, &self_tail);
  a.scores[0] = (Lanes((self[0] + self[1]) + (self[2] + self[3])) + self_tail) * a.scale;
  // Token-major keys: every token's score is its own lane, summed over x components then y.
  int j = 0;
  for (; j + 8 <= a.n; j += 8) {
    V8 acc[kPartials] = {};
    TokenLanes(a.qx, a.tokens_kx + j, a.g, a.n, acc);
    TokenLanes(a.qy, a.tokens_ky + j, a.g, a.n, acc);
    Store8(a.scores + 1 + j, ((acc[0] + acc[1]) + (acc[2] + acc[3])) * a.scale);
  }
  for (; j < a.n; ++j) {
    float acc[kPartials] = {};
    TokenScalar(a.qx, a.tokens_kx + j, a.g, a.n, acc);
    TokenScalar(a.qy, a.tokens_ky + j, a.g, a.n, acc);
    a.scores[1 + j] = ((acc[0] + acc[1]) + (acc[2] + acc[3])) * a.scale;
  }
}

// exp(x) for x <= 0 (softmax inputs minus their maximum), eight lanes: x = k ln 2 + r with
// |r| <= ln 2 / 2, exp(r) by Cephes' degree-5 polynomial (about 1 ulp), times 2^k through the
// exponent bits. Below -87 the result is 0 instead of a denormal.
typedef int V8i __attribute__((vector_size(32), aligned(4)));
__attribute__((always_inline)) inline V8 ExpNonPositive(V8 x) {
  const V8 lo = x < -87.0f ? V8{} - 87.0f : x;  // (vector ?: needs both sides vectors)
  V8 t = lo * 1.44269504088896341f + 0.5f;
  V8i k = __builtin_convertvector(t, V8i);
  V8 kf = __builtin_convertvector(k, V8);
  const V8i above = kf > t;  // truncation rounded a negative t up: step down to the floor
  k += above;
  kf += __builtin_convertvector(above, V8);
  V8 r = lo - kf * 0.693359375f;
  r = r - kf * -2.12194440e-4f;
  V8 y = r * 1.9875691500e-4f + 1.3981999507e-3f;
  y = y * r + 8.3334519073e-3f;
  y = y * r + 4.1665795894e-2f;
  y = y * r + 1.6666665459e-1f;
  y = y * r + 5.0000001201e-1f;
  y = y * (r * r) + r + 1.0f;
  const V8i bits = (k + 127) << 23;
  V8 scale;
  __builtin_memcpy(&scale, &bits, sizeof scale);
  const V8i keep = x >= -87.0f;
  V8 out = y * scale;
  V8i out_bits;
  __builtin_memcpy(&out_bits, &out, sizeof out);
  out_bits &= keep;
  __builtin_memcpy(&out, &out_bits, sizeof out);
  return out;
}

// In place over w[0, count): w = exp(w - max w) / sum. Lanes past count (the buffer holds
// count rounded up to 8) are zeroed before the sum, which adds the lane-wise partials in a fixed
// order, so the weights depend only on the scores.
__attribute__((always_inline)) inline void HeadSoftmaxBody(const HeadSoftmaxArgs& a) {
  float top = a.w[0];
  for (int j = 1; j < a.count; ++j) top = a.w[j] > top ? a.w[j] : top;
  const V8i lane = {0, 1, 2, 3, 4, 5, 6, 7};
  V8 sum = {};
  for (int j = 0; j < a.count; j += 8) {
    const V8i inside = lane < a.count - j;
    V8 e = ExpNonPositive(Load8(a.w + j) - top);
    V8i bits;
    __builtin_memcpy(&bits, &e, sizeof e);
    bits &= inside;
    __builtin_memcpy(&e, &bits, sizeof e);
    Store8(a.w + j, e);
    sum += e;
  }
  const float inv = 1.0f / Lanes(sum);
  for (int j = 0; j < a.count; j += 8) Store8(a.w + j, Load8(a.w + j) * inv);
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
EQUIDIFF_DISPATCHED_KERNEL(HeadSoftmax, HeadSoftmaxArgs, HeadSoftmaxBody)
EQUIDIFF_DISPATCHED_KERNEL(HeadValues, HeadValuesArgs, HeadValuesBody)

}  // namespace equidiff
