// gemm.h's kernel for AVX-512F: 32 zmm registers hold 4 x 6 accumulators of 16 floats (a row
// block of 64 rows) plus A's 4 vectors and a broadcast.
#include "gemm_simd_kernels.h"

#include <immintrin.h>

#define EQUIDIFF_SIMD_TARGET __attribute__((target("avx512f")))

namespace equidiff {
namespace {

struct Simd {
  using V = __m512;
  using Mask = __mmask16;
  static constexpr int kLanes = 16;
  static constexpr int kTiles = 4;
  EQUIDIFF_SIMD_TARGET static V Zero() { return _mm512_setzero_ps(); }
  EQUIDIFF_SIMD_TARGET static V Load(const float* p) { return _mm512_loadu_ps(p); }
  EQUIDIFF_SIMD_TARGET static V Set1(float x) { return _mm512_set1_ps(x); }
  EQUIDIFF_SIMD_TARGET static V Fma(V a, V b, V acc) { return _mm512_fmadd_ps(a, b, acc); }
  EQUIDIFF_SIMD_TARGET static Mask MaskFor(int rows) {
    return rows >= kLanes ? static_cast<Mask>(0xFFFF) : static_cast<Mask>((1u << rows) - 1);
  }
  EQUIDIFF_SIMD_TARGET static V LoadMasked(Mask m, const float* p) { return _mm512_maskz_loadu_ps(m, p); }
  EQUIDIFF_SIMD_TARGET static void Store(float* p, V v) { _mm512_storeu_ps(p, v); }
  EQUIDIFF_SIMD_TARGET static void StoreMasked(float* p, Mask m, V v) { _mm512_mask_storeu_ps(p, m, v); }
};

}  // namespace

#define EQUIDIFF_SIMD_GEMM GemmAvx512
#include "gemm_simd_block.h"

}  // namespace equidiff
