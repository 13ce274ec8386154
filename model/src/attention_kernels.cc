#include "attention_kernels.h"

#include <immintrin.h>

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

// Sixteen floats (one zmm), for the AVX-512 softmax's reductions.
typedef float V16 __attribute__((vector_size(64), aligned(4)));
typedef int V8i __attribute__((vector_size(32), aligned(4)));

// exp(x) for x <= 0 (softmax inputs minus their maximum), eight lanes: x = k ln 2 + r with
// |r| <= ln 2 / 2, exp(r) by Cephes' degree-5 polynomial (about 1 ulp), times 2^k through the
// exponent bits. Below -87 the result is 0 instead of a denormal; a NaN stays NaN. Inputs are
// clamped before the float-to-int conversion, which is undefined for NaN and out-of-range values.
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

// The 16 lanes of v combined (their maximum, or their sum) in one fixed order: halves, then
// quarters, ... Generic-vector shuffles, which GCC 12 and clang both take: GCC 12's
// _mm512_reduce_*_ps and _mm512_max_ps warn inside its own header.
template <bool kMax>
__attribute__((target("avx512f"), always_inline)) inline float Reduce16(V16 v) {
  auto combine = [](V16 a, V16 b) __attribute__((target("avx512f"))) {
    if constexpr (kMax) return a > b ? a : b;
    else return a + b;
  };
  v = combine(v, __builtin_shufflevector(v, v, 8, 9, 10, 11, 12, 13, 14, 15, 0, 1, 2, 3, 4, 5, 6, 7));
  v = combine(v, __builtin_shufflevector(v, v, 4, 5, 6, 7, 0, 1, 2, 3, 12, 13, 14, 15, 8, 9, 10, 11));
  v = combine(v, __builtin_shufflevector(v, v, 2, 3, 0, 1, 6, 7, 4, 5, 10, 11, 8, 9, 14, 15, 12, 13));
  v = combine(v, __builtin_shufflevector(v, v, 1, 0, 3, 2, 5, 4, 7, 6, 9, 8, 11, 10, 13, 12, 15, 14));
  return v[0];
}

// ExpNonPositive on 16 lanes in AVX-512 intrinsics (clang will not pass a 512-bit vector to a
// helper without a target): the same range reduction and polynomial, k = floor(t)
// by rounding down, fused multiply-adds. (The all-lanes masks: GCC 12's unmasked forms of three of
// these intrinsics warn inside its own header.)
__attribute__((target("avx512f"), always_inline)) inline __m512 Exp16(__m512 x) {
  constexpr __mmask16 kAll = 0xFFFF;
  const __mmask16 in_range = _mm512_cmp_ps_mask(x, _mm512_set1_ps(-87.0f), _CMP_GE_OQ);  // false for NaN
  const __m512 lo = _mm512_mask_mov_ps(_mm512_set1_ps(-87.0f), in_range, x);
  const __m512 t = _mm512_fmadd_ps(lo, _mm512_set1_ps(1.44269504088896341f), _mm512_set1_ps(0.5f));
  const __m512 kf = _mm512_maskz_roundscale_ps(kAll, t, _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC);
  __m512 r = _mm512_fnmadd_ps(kf, _mm512_set1_ps(0.693359375f), lo);
  r = _mm512_fnmadd_ps(kf, _mm512_set1_ps(-2.12194440e-4f), r);
  __m512 y = _mm512_fmadd_ps(r, _mm512_set1_ps(1.9875691500e-4f), _mm512_set1_ps(1.3981999507e-3f));
  y = _mm512_fmadd_ps(y, r, _mm512_set1_ps(8.3334519073e-3f));
  y = _mm512_fmadd_ps(y, r, _mm512_set1_ps(4.1665795894e-2f));
  y = _mm512_fmadd_ps(y, r, _mm512_set1_ps(1.6666665459e-1f));
  y = _mm512_fmadd_ps(y, r, _mm512_set1_ps(5.0000001201e-1f));
  y = _mm512_add_ps(_mm512_fmadd_ps(y, _mm512_mul_ps(r, r), r), _mm512_set1_ps(1.0f));
  const __m512i k = _mm512_maskz_cvttps_epi32(kAll, kf);  // in [-126, 0]: a normal power of two
  const __m512i exponent = _mm512_add_epi32(k, _mm512_set1_epi32(127));
  const __m512 two_k = _mm512_castsi512_ps(_mm512_maskz_slli_epi32(kAll, exponent, 23));
  const __m512 out = _mm512_maskz_mul_ps(in_range, y, two_k);
  return _mm512_mask_mov_ps(out, _mm512_cmp_ps_mask(x, x, _CMP_UNORD_Q), x);  // a NaN stays NaN
}

// The AVX-512 version in groups of 16 lanes (with 33 scores, 3 groups instead of 5 of 8), the
// tail masked. The maximum skips NaN scores after the first, as the scalar loop above does (a
// NaN score still comes out NaN through exp); the lanes' sums are added in one fixed order.
__attribute__((target("avx512f"))) void HeadSoftmaxAvx512(const HeadSoftmaxArgs& a) {
  auto inside = [&](int j) {
    return static_cast<__mmask16>(a.count - j >= 16 ? 0xFFFF : (1u << (a.count - j)) - 1);
  };
  __m512 tops = _mm512_set1_ps(a.w[0]);
  for (int j = 0; j < a.count; j += 16) {
    const __m512 v = _mm512_maskz_loadu_ps(inside(j), a.w + j);
    tops = _mm512_mask_mov_ps(tops, _mm512_mask_cmp_ps_mask(inside(j), v, tops, _CMP_GT_OQ), v);
  }
  const __m512 top = _mm512_set1_ps(Reduce16<true>((V16)tops));
  __m512 sum = _mm512_setzero_ps();
  for (int j = 0; j < a.count; j += 16) {
    const __m512 v = _mm512_maskz_loadu_ps(inside(j), a.w + j);
    const __m512 e = _mm512_maskz_mov_ps(inside(j), Exp16(_mm512_sub_ps(v, top)));
    _mm512_storeu_ps(a.w + j, e);
    sum = _mm512_add_ps(sum, e);
  }
  const __m512 inv = _mm512_set1_ps(1.0f / Reduce16<false>((V16)sum));
  for (int j = 0; j < a.count; j += 16) _mm512_storeu_ps(a.w + j, _mm512_mul_ps(_mm512_loadu_ps(a.w + j), inv));
}

__attribute__((target("avx2,fma"))) void HeadSoftmaxAvx2(const HeadSoftmaxArgs& a) { HeadSoftmaxBody(a); }
void HeadSoftmaxBaseline(const HeadSoftmaxArgs& a) { HeadSoftmaxBody(a); }

}  // namespace

EQUIDIFF_DISPATCHED_KERNEL(SelfScore, SelfScoreArgs, SelfScoreBody)
void HeadSoftmax(const HeadSoftmaxArgs& a) {
  static const auto kernel = PickForCpu<void (*)(const HeadSoftmaxArgs&)>(HeadSoftmaxAvx512, HeadSoftmaxAvx2,
                                                                           HeadSoftmaxBaseline);
  kernel(a);
}

}  // namespace equidiff
