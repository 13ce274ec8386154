#include "equidiff/gemm_bf16.h"

#include <immintrin.h>

#include <algorithm>
#include <cstdlib>
#include <cstring>

// Only these functions use AVX512-BF16; the rest of the binary stays baseline x86-64.
#define EQUIDIFF_BF16_TARGET __attribute__((target("avx512f,avx512bf16")))

namespace equidiff {
namespace {

constexpr int kLanes = 16;  // fp32 lanes per zmm: rows of C per tile
constexpr int kTiles = 4;   // tiles per row block: 64 rows, 16 KiB of W for k = 128 (stays in L1)
constexpr int kCols = 6;    // columns per register block: 4 x 6 accumulators + 4 weight registers
// Columns rounded to bf16 per pass. Their pairs (12 KiB for k = 128) stay in L1 beside one row
// block's weights while every column block uses them; W is re-read from L2 once per pass.
constexpr int kChunk = 48;

// B's columns [0, n) -> bf16 pairs, column j at xb + j * pairs. 32 floats in, 16 pairs out per
// instruction; masked loads read zeros past k, so an odd k gets its zero partner.
EQUIDIFF_BF16_TARGET void ConvertColumns(const float* b, int ldb, int k, int n, uint32_t* xb) {
  const int pairs = (k + 1) / 2;
  for (int j = 0; j < n; ++j) {
    const float* col = b + static_cast<long>(j) * ldb;
    uint32_t* dst = xb + static_cast<long>(j) * pairs;
    for (int e = 0; e < k; e += 2 * kLanes) {
      const int left = k - e;
      const __mmask16 lo = left >= 16 ? 0xFFFF : static_cast<__mmask16>((1u << left) - 1);
      const __mmask16 hi = left >= 32 ? 0xFFFF : left > 16 ? static_cast<__mmask16>((1u << (left - 16)) - 1) : 0;
      const __m512 vlo = _mm512_maskz_loadu_ps(lo, col + e);
      const __m512 vhi = _mm512_maskz_loadu_ps(hi, col + e + kLanes);
      // Element e + t of the column becomes bf16 word t: word 2p low, 2p + 1 high, as packed W.
      const __m512i v = reinterpret_cast<__m512i>(_mm512_cvtne2ps_pbh(vhi, vlo));
      const int np = std::min(kLanes, pairs - e / 2);
      _mm512_mask_storeu_epi32(dst + e / 2, np >= 16 ? 0xFFFF : static_cast<__mmask16>((1u << np) - 1), v);
    }
  }
}

// C rows [row0, row0 + 16 R) for N columns (C column j at c + j * ldc, its pairs at xb + j *
// pairs). One accumulator per (tile, column), k-pairs in order: a fixed sequence per element.
template <int R, int N>
EQUIDIFF_BF16_TARGET inline void Block(const PackedBf16& w, const uint32_t* xb, int pairs, float* c, int ldc,
                                       int row0) {
  __m512 acc[R][N];
  for (int r = 0; r < R; ++r)
    for (int j = 0; j < N; ++j) acc[r][j] = _mm512_setzero_ps();
  const uint32_t* wp = w.data() + row0;
  const int stride = w.padded_rows();
  for (int p = 0; p < pairs; ++p, wp += stride) {
    __m512bh wv[R];
    for (int r = 0; r < R; ++r) wv[r] = reinterpret_cast<__m512bh>(_mm512_load_si512(wp + kLanes * r));
    for (int j = 0; j < N; ++j) {
      const __m512bh xv = reinterpret_cast<__m512bh>(_mm512_set1_epi32(static_cast<int>(xb[j * pairs + p])));
      for (int r = 0; r < R; ++r) acc[r][j] = _mm512_dpbf16_ps(acc[r][j], wv[r], xv);
    }
  }
  for (int j = 0; j < N; ++j)
    for (int r = 0; r < R; ++r) {
      float* dst = c + static_cast<long>(j) * ldc + row0 + kLanes * r;
      const int left = w.rows() - (row0 + kLanes * r);
      if (left >= kLanes) _mm512_storeu_ps(dst, acc[r][j]);
      else if (left > 0) _mm512_mask_storeu_ps(dst, static_cast<__mmask16>((1u << left) - 1), acc[r][j]);
    }
}

// One row block over every column of a pass: kCols at a time, then 4, 2, 1 for the rest.
template <int R>
EQUIDIFF_BF16_TARGET void RowBlock(const PackedBf16& w, const uint32_t* xb, float* c, int ldc, int n, int row0) {
  const int pairs = w.pairs();
  int j = 0;
  for (; j + kCols <= n; j += kCols) Block<R, kCols>(w, xb + j * pairs, pairs, c + static_cast<long>(j) * ldc, ldc, row0);
  for (; j + 4 <= n; j += 4) Block<R, 4>(w, xb + j * pairs, pairs, c + static_cast<long>(j) * ldc, ldc, row0);
  for (; j + 2 <= n; j += 2) Block<R, 2>(w, xb + j * pairs, pairs, c + static_cast<long>(j) * ldc, ldc, row0);
  for (; j < n; ++j) Block<R, 1>(w, xb + j * pairs, pairs, c + static_cast<long>(j) * ldc, ldc, row0);
}

EQUIDIFF_BF16_TARGET void Pass(const PackedBf16& w, const uint32_t* xb, float* c, int ldc, int n) {
  const int tiles = w.padded_rows() / kLanes;
  int t = 0;
  for (; t + kTiles <= tiles; t += kTiles) RowBlock<kTiles>(w, xb, c, ldc, n, t * kLanes);
  switch (tiles - t) {
    case 3: RowBlock<3>(w, xb, c, ldc, n, t * kLanes); break;
    case 2: RowBlock<2>(w, xb, c, ldc, n, t * kLanes); break;
    case 1: RowBlock<1>(w, xb, c, ldc, n, t * kLanes); break;
    default: break;
  }
}

}  // namespace

void PackedBf16::Free::operator()(uint32_t* p) const { std::free(p); }

PackedBf16::PackedBf16(const float* w, int ldw, int m, int k) : m_(m), k_(k), m_pad_((m + kLanes - 1) / kLanes * kLanes) {
  const size_t n = static_cast<size_t>(pairs()) * m_pad_;
  data_.reset(static_cast<uint32_t*>(std::aligned_alloc(64, std::max<size_t>(64, (n * 4 + 63) / 64 * 64))));
  std::memset(data_.get(), 0, n * 4);
  for (int p = 0; p < pairs(); ++p)
    for (int i = 0; i < m; ++i) {
      const uint32_t lo = ToBf16(w[static_cast<long>(2 * p) * ldw + i]);
      const uint32_t hi = 2 * p + 1 < k ? ToBf16(w[static_cast<long>(2 * p + 1) * ldw + i]) : 0;
      data_[static_cast<size_t>(p) * m_pad_ + i] = lo | hi << 16;
    }
}

bool CpuHasBf16() {
  __builtin_cpu_init();
  return __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bf16");
}

uint16_t ToBf16(float f) {
  uint32_t u;
  std::memcpy(&u, &f, 4);
  u += 0x7FFF + ((u >> 16) & 1);  // ties to even
  return static_cast<uint16_t>(u >> 16);
}

float FromBf16(uint16_t h) {
  const uint32_t u = static_cast<uint32_t>(h) << 16;
  float f;
  std::memcpy(&f, &u, 4);
  return f;
}

int GemmBf16ScratchSize(int k) { return kChunk * ((k + 1) / 2); }

EQUIDIFF_BF16_TARGET void GemmBf16(const PackedBf16& w, const float* b, int ldb, float* c, int ldc, int n,
                                   uint32_t* scratch) {
  for (int j0 = 0; j0 < n; j0 += kChunk) {
    const int cols = std::min(kChunk, n - j0);
    ConvertColumns(b + static_cast<long>(j0) * ldb, ldb, w.cols(), cols, scratch);
    Pass(w, scratch, c + static_cast<long>(j0) * ldc, ldc, cols);
  }
}

}  // namespace equidiff
