#include "equidiff/gemm_int8.h"

#include <immintrin.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>

// Only these functions use AVX512-VNNI; the rest of the binary stays baseline x86-64. Conversions
// use the maskz_ forms with a full mask: the plain ones trip GCC 12's -Wmaybe-uninitialized.
#define EQUIDIFF_VNNI_TARGET __attribute__((target("avx512f,avx512vnni")))

namespace equidiff {
namespace {

constexpr int kLanes = 16;  // int32 lanes per zmm: rows of C per tile
constexpr int kTiles = 4;   // tiles per row block, as the bf16 kernel: 64 rows
constexpr int kCols = 6;    // columns per register block: 4 x 6 accumulators + 4 weight registers
constexpr int kChunk = 48;  // columns quantised per pass (6 KiB of codes for k = 128: stays in L1)

// A column's codes take whole zmm-halves of 16 bytes, so its vector stores never reach the next.
int ColumnStride(int k) { return ((k + 3) / 4 + 3) / 4 * 4; }

template <typename T>
T* AlignedZeros(size_t count) {
  const size_t bytes = std::max<size_t>(64, (count * sizeof(T) + 63) / 64 * 64);
  T* p = static_cast<T*>(std::aligned_alloc(64, bytes));
  std::memset(p, 0, bytes);
  return p;
}

// Int8ColumnMax, vectorised: a maximum is exact in any order, so the two agree bit for bit.
EQUIDIFF_VNNI_TARGET float ColumnMax(const float* col, int k) {
  __m512 lanes = _mm512_setzero_ps();
  for (int e = 0; e < k; e += kLanes) {
    const int left = k - e;
    const __mmask16 mask = left >= kLanes ? 0xFFFF : static_cast<__mmask16>((1u << left) - 1);
    lanes = _mm512_maskz_max_ps(0xFFFF, lanes, _mm512_abs_ps(_mm512_maskz_loadu_ps(mask, col + e)));
  }
  alignas(64) float lane[kLanes];
  _mm512_store_ps(lane, lanes);
  return *std::max_element(lane, lane + kLanes);
}

// One column's codes, 16 at a time over the column's whole stride: masked loads read zeros past
// k, which quantise to the zero code 128 (W's padding is zero anyway). cvtps rounds to nearest
// even (the default MXCSR), as Int8Code's nearbyint.
EQUIDIFF_VNNI_TARGET void WriteCodes(const float* col, int k, float max_abs, int stride, uint8_t* dst) {
  const __m512 inv = _mm512_set1_ps(max_abs > 0.0f ? 127.0f / max_abs : 0.0f);
  const __m512i offset = _mm512_set1_epi32(128);
  for (int e = 0; e < stride * 4; e += kLanes) {
    const int left = k - e;
    const __mmask16 mask = left >= kLanes ? 0xFFFF : left > 0 ? static_cast<__mmask16>((1u << left) - 1) : 0;
    const __m512 scaled = _mm512_mul_ps(_mm512_maskz_loadu_ps(mask, col + e), inv);
    const __m512i code = _mm512_add_epi32(_mm512_maskz_cvtps_epi32(0xFFFF, scaled), offset);
    _mm_storeu_si128(reinterpret_cast<__m128i*>(dst + e), _mm512_maskz_cvtepi32_epi8(0xFFFF, code));
  }
}

// B's columns [0, n) -> codes (column j at xq + j * ColumnStride(k)) and scales[j].
EQUIDIFF_VNNI_TARGET void QuantizeColumns(const float* b, int ldb, int k, int n, uint32_t* xq, float* scales) {
  const int stride = ColumnStride(k);
  for (int j = 0; j < n; ++j) {
    const float* col = b + static_cast<long>(j) * ldb;
    const float max_abs = ColumnMax(col, k);
    scales[j] = max_abs / 127.0f;
    WriteCodes(col, k, max_abs, stride, reinterpret_cast<uint8_t*>(xq + static_cast<long>(j) * stride));
  }
}

// The full register block, 4 tiles x 6 columns, written out: 24 accumulators (zmm0-23), 4 weight
// registers, 1 broadcast. GCC 12 compiles the intrinsic loop of Block with a register copy per
// vpdpbusd at this size and spills the accumulators, under half this block's rate (docs/int8.md).
// sums[(4 j + r) * 16 ..] receive the accumulators: exact integer sums, as the loop's. quads >= 1.
EQUIDIFF_VNNI_TARGET void Quads4x6(const uint32_t* wp, int weight_stride, const uint32_t* xq, int stride, int quads,
                                   int32_t* sums) {
  const uint32_t* x3 = xq + 3 * stride;
  const long wstep = 4L * weight_stride, xstep = 4L * stride;
  long n = quads;
  asm volatile(
      "vpxord %%zmm0, %%zmm0, %%zmm0\n"
      "vpxord %%zmm1, %%zmm1, %%zmm1\n"
      "vpxord %%zmm2, %%zmm2, %%zmm2\n"
      "vpxord %%zmm3, %%zmm3, %%zmm3\n"
      "vpxord %%zmm4, %%zmm4, %%zmm4\n"
      "vpxord %%zmm5, %%zmm5, %%zmm5\n"
      "vpxord %%zmm6, %%zmm6, %%zmm6\n"
      "vpxord %%zmm7, %%zmm7, %%zmm7\n"
      "vpxord %%zmm8, %%zmm8, %%zmm8\n"
      "vpxord %%zmm9, %%zmm9, %%zmm9\n"
      "vpxord %%zmm10, %%zmm10, %%zmm10\n"
      "vpxord %%zmm11, %%zmm11, %%zmm11\n"
      "vpxord %%zmm12, %%zmm12, %%zmm12\n"
      "vpxord %%zmm13, %%zmm13, %%zmm13\n"
      "vpxord %%zmm14, %%zmm14, %%zmm14\n"
      "vpxord %%zmm15, %%zmm15, %%zmm15\n"
      "vpxord %%zmm16, %%zmm16, %%zmm16\n"
      "vpxord %%zmm17, %%zmm17, %%zmm17\n"
      "vpxord %%zmm18, %%zmm18, %%zmm18\n"
      "vpxord %%zmm19, %%zmm19, %%zmm19\n"
      "vpxord %%zmm20, %%zmm20, %%zmm20\n"
      "vpxord %%zmm21, %%zmm21, %%zmm21\n"
      "vpxord %%zmm22, %%zmm22, %%zmm22\n"
      "vpxord %%zmm23, %%zmm23, %%zmm23\n"
      "1:\n"
      "vmovdqa64 0(%[w]), %%zmm24\n"
      "vmovdqa64 64(%[w]), %%zmm25\n"
      "vmovdqa64 128(%[w]), %%zmm26\n"
      "vmovdqa64 192(%[w]), %%zmm27\n"
      "vpbroadcastd (%[x0]), %%zmm28\n"
      "vpdpbusd %%zmm24, %%zmm28, %%zmm0\n"
      "vpdpbusd %%zmm25, %%zmm28, %%zmm1\n"
      "vpdpbusd %%zmm26, %%zmm28, %%zmm2\n"
      "vpdpbusd %%zmm27, %%zmm28, %%zmm3\n"
      "vpbroadcastd (%[x0],%[xs],1), %%zmm28\n"
      "vpdpbusd %%zmm24, %%zmm28, %%zmm4\n"
      "vpdpbusd %%zmm25, %%zmm28, %%zmm5\n"
      "vpdpbusd %%zmm26, %%zmm28, %%zmm6\n"
      "vpdpbusd %%zmm27, %%zmm28, %%zmm7\n"
      "vpbroadcastd (%[x0],%[xs],2), %%zmm28\n"
      "vpdpbusd %%zmm24, %%zmm28, %%zmm8\n"
      "vpdpbusd %%zmm25, %%zmm28, %%zmm9\n"
      "vpdpbusd %%zmm26, %%zmm28, %%zmm10\n"
      "vpdpbusd %%zmm27, %%zmm28, %%zmm11\n"
      "vpbroadcastd (%[x3]), %%zmm28\n"
      "vpdpbusd %%zmm24, %%zmm28, %%zmm12\n"
      "vpdpbusd %%zmm25, %%zmm28, %%zmm13\n"
      "vpdpbusd %%zmm26, %%zmm28, %%zmm14\n"
      "vpdpbusd %%zmm27, %%zmm28, %%zmm15\n"
      "vpbroadcastd (%[x3],%[xs],1), %%zmm28\n"
      "vpdpbusd %%zmm24, %%zmm28, %%zmm16\n"
      "vpdpbusd %%zmm25, %%zmm28, %%zmm17\n"
      "vpdpbusd %%zmm26, %%zmm28, %%zmm18\n"
      "vpdpbusd %%zmm27, %%zmm28, %%zmm19\n"
      "vpbroadcastd (%[x3],%[xs],2), %%zmm28\n"
      "vpdpbusd %%zmm24, %%zmm28, %%zmm20\n"
      "vpdpbusd %%zmm25, %%zmm28, %%zmm21\n"
      "vpdpbusd %%zmm26, %%zmm28, %%zmm22\n"
      "vpdpbusd %%zmm27, %%zmm28, %%zmm23\n"
      "add %[ws], %[w]\n"
      "add $4, %[x0]\n"
      "add $4, %[x3]\n"
      "dec %[n]\n"
      "jnz 1b\n"
      "vmovdqa64 %%zmm0, 0(%[out])\n"
      "vmovdqa64 %%zmm1, 64(%[out])\n"
      "vmovdqa64 %%zmm2, 128(%[out])\n"
      "vmovdqa64 %%zmm3, 192(%[out])\n"
      "vmovdqa64 %%zmm4, 256(%[out])\n"
      "vmovdqa64 %%zmm5, 320(%[out])\n"
      "vmovdqa64 %%zmm6, 384(%[out])\n"
      "vmovdqa64 %%zmm7, 448(%[out])\n"
      "vmovdqa64 %%zmm8, 512(%[out])\n"
      "vmovdqa64 %%zmm9, 576(%[out])\n"
      "vmovdqa64 %%zmm10, 640(%[out])\n"
      "vmovdqa64 %%zmm11, 704(%[out])\n"
      "vmovdqa64 %%zmm12, 768(%[out])\n"
      "vmovdqa64 %%zmm13, 832(%[out])\n"
      "vmovdqa64 %%zmm14, 896(%[out])\n"
      "vmovdqa64 %%zmm15, 960(%[out])\n"
      "vmovdqa64 %%zmm16, 1024(%[out])\n"
      "vmovdqa64 %%zmm17, 1088(%[out])\n"
      "vmovdqa64 %%zmm18, 1152(%[out])\n"
      "vmovdqa64 %%zmm19, 1216(%[out])\n"
      "vmovdqa64 %%zmm20, 1280(%[out])\n"
      "vmovdqa64 %%zmm21, 1344(%[out])\n"
      "vmovdqa64 %%zmm22, 1408(%[out])\n"
      "vmovdqa64 %%zmm23, 1472(%[out])\n"
      : [w] "+r"(wp), [x0] "+r"(xq), [x3] "+r"(x3), [n] "+r"(n)
      : [ws] "r"(wstep), [xs] "r"(xstep), [out] "r"(sums)
      : "memory", "cc",
        "xmm0", "xmm1", "xmm2", "xmm3", "xmm4", "xmm5", "xmm6", "xmm7", "xmm8", "xmm9", "xmm10", "xmm11",
        "xmm12", "xmm13", "xmm14", "xmm15", "xmm16", "xmm17", "xmm18", "xmm19", "xmm20", "xmm21", "xmm22",
        "xmm23", "xmm24", "xmm25", "xmm26", "xmm27", "xmm28");
}

// C rows [row0, row0 + 16 R) for N columns (C column j at c + j * ldc, its codes at xq + j *
// stride). One exact int32 accumulator per (tile, column); then (sum - offset) * scale(row) * scale(column).
template <int R, int N>
EQUIDIFF_VNNI_TARGET inline void Block(const PackedInt8& w, const uint32_t* xq, int stride, const float* xs, float* c,
                                       int ldc, int row0) {
  __m512i acc[R][N];
  const uint32_t* wp = w.data() + row0;
  const int rows = w.padded_rows(), quads = w.quads();
  if constexpr (R == 4 && N == 6) {
    alignas(64) int32_t sums[R * N * kLanes];
    Quads4x6(wp, rows, xq, stride, quads, sums);
    for (int r = 0; r < R; ++r)
      for (int j = 0; j < N; ++j) acc[r][j] = _mm512_load_si512(sums + (4 * j + r) * kLanes);
  } else {
    for (int r = 0; r < R; ++r)
      for (int j = 0; j < N; ++j) acc[r][j] = _mm512_setzero_si512();
    for (int q = 0; q < quads; ++q, wp += rows) {
      __m512i wv[R];
      for (int r = 0; r < R; ++r) wv[r] = _mm512_load_si512(wp + kLanes * r);
      for (int j = 0; j < N; ++j) {
        const __m512i xv = _mm512_set1_epi32(static_cast<int>(xq[j * stride + q]));
        for (int r = 0; r < R; ++r) acc[r][j] = _mm512_dpbusd_epi32(acc[r][j], xv, wv[r]);
      }
    }
  }
  for (int r = 0; r < R; ++r) {
    const __m512i off = _mm512_load_si512(w.offsets() + row0 + kLanes * r);
    const __m512 ws = _mm512_load_ps(w.scales() + row0 + kLanes * r);
    const int left = w.rows() - (row0 + kLanes * r);
    for (int j = 0; j < N; ++j) {
      const __m512 sum = _mm512_maskz_cvtepi32_ps(0xFFFF, _mm512_sub_epi32(acc[r][j], off));  // exact below 2^24
      const __m512 v = _mm512_mul_ps(_mm512_mul_ps(sum, ws), _mm512_set1_ps(xs[j]));
      float* dst = c + static_cast<long>(j) * ldc + row0 + kLanes * r;
      if (left >= kLanes) _mm512_storeu_ps(dst, v);
      else if (left > 0) _mm512_mask_storeu_ps(dst, static_cast<__mmask16>((1u << left) - 1), v);
    }
  }
}

// One row block over every column of a pass: kCols at a time, then 4, 2, 1 for the rest.
template <int R>
EQUIDIFF_VNNI_TARGET void RowBlock(const PackedInt8& w, const uint32_t* xq, int stride, const float* xs, float* c,
                                   int ldc, int n, int row0) {
  int j = 0;
  auto at = [&](int j0) { return c + static_cast<long>(j0) * ldc; };
  for (; j + kCols <= n; j += kCols) Block<R, kCols>(w, xq + j * stride, stride, xs + j, at(j), ldc, row0);
  for (; j + 4 <= n; j += 4) Block<R, 4>(w, xq + j * stride, stride, xs + j, at(j), ldc, row0);
  for (; j + 2 <= n; j += 2) Block<R, 2>(w, xq + j * stride, stride, xs + j, at(j), ldc, row0);
  for (; j < n; ++j) Block<R, 1>(w, xq + j * stride, stride, xs + j, at(j), ldc, row0);
}

EQUIDIFF_VNNI_TARGET void Pass(const PackedInt8& w, const uint32_t* xq, int stride, const float* xs, float* c, int ldc,
                               int n) {
  const int tiles = w.padded_rows() / kLanes;
  int t = 0;
  for (; t + kTiles <= tiles; t += kTiles) RowBlock<kTiles>(w, xq, stride, xs, c, ldc, n, t * kLanes);
  switch (tiles - t) {
    case 3: RowBlock<3>(w, xq, stride, xs, c, ldc, n, t * kLanes); break;
    case 2: RowBlock<2>(w, xq, stride, xs, c, ldc, n, t * kLanes); break;
    case 1: RowBlock<1>(w, xq, stride, xs, c, ldc, n, t * kLanes); break;
    default: break;
  }
}

}  // namespace

void PackedInt8::Free::operator()(void* p) const { std::free(p); }

PackedInt8::PackedInt8(const float* w, int ldw, int m, int k)
    : m_(m), k_(k), m_pad_((m + kLanes - 1) / kLanes * kLanes) {
  data_.reset(AlignedZeros<uint32_t>(static_cast<size_t>(quads()) * m_pad_));
  scales_.reset(AlignedZeros<float>(m_pad_));
  offsets_.reset(AlignedZeros<int32_t>(m_pad_));
  auto* bytes = reinterpret_cast<int8_t*>(data_.get());
  for (int i = 0; i < m; ++i) {
    float mx = 0.0f;
    for (int e = 0; e < k; ++e) mx = std::max(mx, std::fabs(w[static_cast<long>(e) * ldw + i]));
    scales_[i] = mx / 127.0f;
    const float inv = mx > 0.0f ? 127.0f / mx : 0.0f;
    int32_t sum = 0;
    for (int e = 0; e < k; ++e) {
      const auto v = static_cast<int8_t>(std::nearbyint(w[static_cast<long>(e) * ldw + i] * inv));
      bytes[(static_cast<size_t>(e / 4) * m_pad_ + i) * 4 + e % 4] = v;
      sum += v;
    }
    offsets_[i] = 128 * sum;
  }
}

bool CpuHasVnni() {
  __builtin_cpu_init();
  return __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512vnni");
}

float Int8ColumnMax(const float* x, int k) {
  float mx = 0.0f;
  for (int e = 0; e < k; ++e) mx = std::max(mx, std::fabs(x[e]));
  return mx;
}

uint8_t Int8Code(float x, float max_abs) {
  const float inv = max_abs > 0.0f ? 127.0f / max_abs : 0.0f;
  return static_cast<uint8_t>(128 + static_cast<int>(std::nearbyint(x * inv)));
}

int GemmInt8ScratchSize(int k) { return kChunk * ColumnStride(k) + kChunk; }

EQUIDIFF_VNNI_TARGET void GemmInt8(const PackedInt8& w, const float* b, int ldb, float* c, int ldc, int n,
                                   uint32_t* scratch) {
  const int stride = ColumnStride(w.cols());
  float* scales = reinterpret_cast<float*>(scratch + kChunk * stride);
  for (int j0 = 0; j0 < n; j0 += kChunk) {
    const int cols = std::min(kChunk, n - j0);
    QuantizeColumns(b + static_cast<long>(j0) * ldb, ldb, w.cols(), cols, scratch, scales);
    Pass(w, scratch, stride, scales, c + static_cast<long>(j0) * ldc, ldc, cols);
  }
}

}  // namespace equidiff
