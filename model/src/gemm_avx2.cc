// gemm.h's kernel for AVX2 with FMA: 16 ymm registers hold 2 x 6 accumulators of 8 floats (a row
// block of 16 rows) plus A's 2 vectors and a broadcast.
#include "gemm_simd_kernels.h"

#include <immintrin.h>

#define EQUIDIFF_SIMD_TARGET __attribute__((target("avx2,fma")))

namespace equidiff {
namespace {

struct Simd {
  using V = __m256;
  using Mask = __m256i;  // maskload/maskstore take the lanes whose sign bit is set
  static constexpr int kLanes = 8;
  static constexpr int kTiles = 2;
  EQUIDIFF_SIMD_TARGET static V Zero() { return _mm256_setzero_ps(); }
  EQUIDIFF_SIMD_TARGET static V Load(const float* p) { return _mm256_loadu_ps(p); }
  EQUIDIFF_SIMD_TARGET static V Set1(float x) { return _mm256_set1_ps(x); }
  EQUIDIFF_SIMD_TARGET static V Fma(V a, V b, V acc) { return _mm256_fmadd_ps(a, b, acc); }
  EQUIDIFF_SIMD_TARGET static Mask MaskFor(int rows) {
    const __m256i lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    return _mm256_cmpgt_epi32(_mm256_set1_epi32(rows), lane);
  }
  EQUIDIFF_SIMD_TARGET static V LoadMasked(Mask m, const float* p) { return _mm256_maskload_ps(p, m); }
  EQUIDIFF_SIMD_TARGET static void Store(float* p, V v) { _mm256_storeu_ps(p, v); }
  EQUIDIFF_SIMD_TARGET static void StoreMasked(float* p, Mask m, V v) { _mm256_maskstore_ps(p, m, v); }
};

}  // namespace

#define EQUIDIFF_SIMD_GEMM GemmAvx2
#include "gemm_simd_block.h"

}  // namespace equidiff
