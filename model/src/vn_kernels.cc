#include "vn_kernels.h"

#include <cmath>

#include "cpu_dispatch.h"
#include "v8.h"

namespace equidiff {
namespace {

// Sum of eight lanes, in lane order.
__attribute__((always_inline)) inline float LaneSum(V8 v) {
  float s = 0;
  for (int l = 0; l < 8; ++l) s += v[l];
  return s;
}

__attribute__((always_inline)) inline void VnLayerNormBody(const VnLayerNormArgs& a) {
  // The norms go to ox first (ox is free until the end), with their sum.
  V8 sum8 = {};
  int i = 0;
  for (; i + 8 <= a.c; i += 8) {
    const V8 x = Load8(a.vx + i), y = Load8(a.vy + i);
    V8 n = x * x + y * y + a.eps2;
    for (int l = 0; l < 8; ++l) n[l] = std::sqrt(n[l]);
    Store8(a.ox + i, n);
    sum8 += n;
  }
  float sum = LaneSum(sum8);
  for (; i < a.c; ++i) {
    a.ox[i] = std::sqrt(a.vx[i] * a.vx[i] + a.vy[i] * a.vy[i] + a.eps2);
    sum += a.ox[i];
  }
  const float mean = sum / a.c;
  V8 sq8 = {};
  for (i = 0; i + 8 <= a.c; i += 8) {
    const V8 d = Load8(a.ox + i) - mean;
    sq8 += d * d;
  }
  float sq = LaneSum(sq8);
  for (; i < a.c; ++i) sq += (a.ox[i] - mean) * (a.ox[i] - mean);
  const float inv = 1.0f / std::sqrt(sq / a.c + a.ln_eps);
  for (i = 0; i + 8 <= a.c; i += 8) {
    const V8 n = Load8(a.ox + i);
    const V8 scale = ((n - mean) * inv * Load8(a.gamma + i) + Load8(a.beta + i)) / n;
    Store8(a.ox + i, Load8(a.vx + i) * scale);
    Store8(a.oy + i, Load8(a.vy + i) * scale);
  }
  for (; i < a.c; ++i) {
    const float n = a.ox[i];
    const float scale = ((n - mean) * inv * a.gamma[i] + a.beta[i]) / n;
    a.ox[i] = a.vx[i] * scale;
    a.oy[i] = a.vy[i] * scale;
  }
}

__attribute__((always_inline)) inline void VnReluBody(const VnReluArgs& a) {
  int i = 0;
  for (; i + 8 <= a.c; i += 8) {
    const V8 qx = Load8(a.qx + i), qy = Load8(a.qy + i), kx = Load8(a.kx + i), ky = Load8(a.ky + i);
    const V8 dot = qx * kx + qy * ky;
    const V8 f = dot / (kx * kx + ky * ky + a.eps);
    const V8 drop = dot >= 0 ? V8{} : f;  // 0 keeps q as it is
    Store8(a.ox + i, qx - drop * kx);
    Store8(a.oy + i, qy - drop * ky);
  }
  for (; i < a.c; ++i) {
    const float qx = a.qx[i], qy = a.qy[i], kx = a.kx[i], ky = a.ky[i];
    const float dot = qx * kx + qy * ky;
    const float drop = dot >= 0 ? 0.0f : dot / (kx * kx + ky * ky + a.eps);
    a.ox[i] = qx - drop * kx;
    a.oy[i] = qy - drop * ky;
  }
}

__attribute__((always_inline)) inline void GatedAddBody(const GatedAddArgs& a) {
  for (int j = 0; j < a.cols; ++j) {
    const float* in = a.in + static_cast<long>(j) * a.ld;
    float* out = a.out + static_cast<long>(j) * a.ld;
    int i = 0;
    for (; i + 8 <= a.c; i += 8) Store8(out + i, Load8(out + i) + Load8(a.gate + i) * Load8(in + i));
    for (; i < a.c; ++i) out[i] += a.gate[i] * in[i];
  }
}

}  // namespace

EQUIDIFF_DISPATCHED_KERNEL(VnLayerNormRow, VnLayerNormArgs, VnLayerNormBody)
EQUIDIFF_DISPATCHED_KERNEL(VnReluRow, VnReluArgs, VnReluBody)
EQUIDIFF_DISPATCHED_KERNEL(GatedAdd, GatedAddArgs, GatedAddBody)

}  // namespace equidiff
