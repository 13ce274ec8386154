#include "attention_kernels.h"

#include "cpu_dispatch.h"
#include "v8.h"

namespace equidiff {
namespace {

// Four partial sums, combined in one fixed order: a single accumulator made the score a chain of
// 2g dependent multiply-adds. Partial p takes the lanes of channels i = 8p .. 8p + 7 (mod 32).
constexpr int kPartials = 4;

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

__attribute__((always_inline)) inline void SelfScoreBody(const SelfScoreArgs& a) {
  V8 acc[kPartials] = {};
  float tail = 0;
  SelfDot(a.qx, a.kx, a.g, acc, &tail);
  SelfDot(a.qy, a.ky, a.g, acc, &tail);
  *a.out = (Lanes((acc[0] + acc[1]) + (acc[2] + acc[3])) + tail) * a.scale;
}

// exp(x) for x <= 0 (softmax inputs minus their maximum), eight lanes: x = k ln 2 + r with
// |r| <= ln 2 / 2, exp(r) by Cephes' degree-5 polynomial (about 1 ulp), times 2^k through the
// exponent bits. Below -87 the result is 0 instead of a denormal; a NaN stays NaN. Inputs are
// clamped before the float-to-int conversion, which is undefined for NaN and out-of-range values.
typedef int V8i __attribute__((vector_size(32), aligned(4)));
__attribute__((always_inline)) inline V8 ExpNonPositive(V8 x) {
  const V8i in_range = x >= -87.0f;          // false for NaN too
  const V8 lo = in_range ? x : V8{} - 87.0f;  // (vector ?: needs vectors on both sides)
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
  const V8i bits = (k + 127) << 23;  // k in [-126, 0]: a normal power of two
  V8 two_k;
  __builtin_memcpy(&two_k, &bits, sizeof two_k);
  const V8 out = in_range ? y * two_k : V8{};
  return x != x ? x : out;
}

// In place over w[0, count): w = exp(w - max w) / sum. Lanes past count (the buffer holds count
// rounded up to 8; they may hold anything) are set to the maximum before exp and to 0 after it,
// so the sum, which adds the lane-wise partials in a fixed order, depends only on the scores.
__attribute__((always_inline)) inline void HeadSoftmaxBody(const HeadSoftmaxArgs& a) {
  float top = a.w[0];
  for (int j = 1; j < a.count; ++j) top = a.w[j] > top ? a.w[j] : top;
  const V8i lane = {0, 1, 2, 3, 4, 5, 6, 7};
  const V8 tops = V8{} + top;
  V8 sum = {};
  for (int j = 0; j < a.count; j += 8) {
    const V8i inside = lane < a.count - j;
    const V8 v = inside ? Load8(a.w + j) : tops;
    const V8 e = inside ? ExpNonPositive(v - top) : V8{};
    Store8(a.w + j, e);
    sum += e;
  }
  const float inv = 1.0f / Lanes(sum);
  for (int j = 0; j < a.count; j += 8) Store8(a.w + j, Load8(a.w + j) * inv);
}

}  // namespace

EQUIDIFF_DISPATCHED_KERNEL(SelfScore, SelfScoreArgs, SelfScoreBody)
EQUIDIFF_DISPATCHED_KERNEL(HeadSoftmax, HeadSoftmaxArgs, HeadSoftmaxBody)

}  // namespace equidiff
