// The register-blocked kernel of gemm.h's fixed-order product, written once over a vector type.
// Included by one .cc file per instruction set (gemm_avx512.cc, gemm_avx2.cc) after it defines
// EQUIDIFF_SIMD_TARGET (the target attribute) and a traits struct `Simd` with:
//   V, Mask, kLanes (fp32 lanes), kTiles (vectors of A per register block: kTiles x 6
//   accumulators),
//   Zero(), Load(p), Set1(x), Fma(a, b, acc) = a * b + acc in one rounding,
//   MaskFor(rows) (the first `rows` lanes, all if rows >= kLanes),
//   LoadMasked(mask, p) (zeros elsewhere, no access there), Store(p, v), StoreMasked(p, mask, v).
// Intrinsics can only be inlined into code compiled for their instruction set, so the kernel is
// compiled in each including file under that file's target attribute, not shared as a template
// across files. Include it inside namespace equidiff, after `Simd` (in the file's anonymous
// namespace) and after defining EQUIDIFF_SIMD_GEMM, the name of the entry point it defines.
//
// Summation order: every element of C has its own accumulator and takes k = 0, 1, ... in order,
// one fused multiply-add each. That is the same instruction sequence in every block shape, so a
// column's result does not depend on where it sits or on n: what keeps batching bit-identical.
#pragma once

namespace {

// C rows [row0, row0 + kLanes R) for N columns. Only the last tile can be partial (`last`: its
// lanes that hold rows of C); its masked load reads nothing past row m, so A is never read past
// its column. The register loops are unrolled by pragma: left to GCC 12, the accumulators were
// stored to the stack on every k (then 1.2x slower than the compiler-vectorised kernel).
template <int R, int N, bool kPartial>
EQUIDIFF_SIMD_TARGET inline void Block(const float* a, int lda, const float* b, int ldb, float* c, int ldc, int k,
                                       int row0, typename Simd::Mask last) {
  using V = typename Simd::V;
  constexpr int L = Simd::kLanes;
  V acc[R][N];
#pragma GCC unroll 8
  for (int r = 0; r < R; ++r)
#pragma GCC unroll 8
    for (int j = 0; j < N; ++j) acc[r][j] = Simd::Zero();
  const float* ap = a + row0;
  const float* bp[N];
#pragma GCC unroll 8
  for (int j = 0; j < N; ++j) bp[j] = b + static_cast<long>(j) * ldb;
  for (int p = 0; p < k; ++p, ap += lda) {
    V av[R];
#pragma GCC unroll 8
    for (int r = 0; r + 1 < R; ++r) av[r] = Simd::Load(ap + L * r);
    av[R - 1] = kPartial ? Simd::LoadMasked(last, ap + L * (R - 1)) : Simd::Load(ap + L * (R - 1));
#pragma GCC unroll 8
    for (int j = 0; j < N; ++j) {
      const V bv = Simd::Set1(bp[j][p]);
#pragma GCC unroll 8
      for (int r = 0; r < R; ++r) acc[r][j] = Simd::Fma(av[r], bv, acc[r][j]);
    }
  }
#pragma GCC unroll 8
  for (int j = 0; j < N; ++j) {
    float* cj = c + static_cast<long>(j) * ldc + row0;
#pragma GCC unroll 8
    for (int r = 0; r + 1 < R; ++r) Simd::Store(cj + L * r, acc[r][j]);
    if (kPartial) Simd::StoreMasked(cj + L * (R - 1), last, acc[R - 1][j]);
    else Simd::Store(cj + L * (R - 1), acc[R - 1][j]);
  }
}

// Columns [j, j + N) of one row block.
template <int R, int N, bool kPartial>
EQUIDIFF_SIMD_TARGET inline void Columns(const float* a, int lda, const float* b, int ldb, float* c, int ldc, int k,
                                         int row0, typename Simd::Mask last, int j) {
  Block<R, N, kPartial>(a, lda, b + static_cast<long>(j) * ldb, ldb, c + static_cast<long>(j) * ldc, ldc, k, row0, last);
}

// One row block over every column. Blocks of 6, except that a remainder of 1-3 columns is merged
// with the last 6 into two blocks of 3-5: a block of 2 keeps too few multiply-adds in flight (at
// 20 columns, 6+6+6+2 spent a fifth of the product's time in its last block). Each broadcast of
// B feeds R fused multiply-adds; A's block is re-read from cache for each column block.
template <int R, bool kPartial>
EQUIDIFF_SIMD_TARGET void RowBlock(const float* a, int lda, const float* b, int ldb, float* c, int ldc, int m, int k,
                                   int n, int row0) {
  const auto last = Simd::MaskFor(m - (row0 + Simd::kLanes * (R - 1)));
  const int tail = n % 6;
  const int sixes = n / 6 - (n >= 6 && tail >= 1 && tail <= 3 ? 1 : 0);
  int j = 0;
  for (int s = 0; s < sixes; ++s, j += 6) Columns<R, 6, kPartial>(a, lda, b, ldb, c, ldc, k, row0, last, j);
  switch (n - j) {  // 0, 4, 5, 7, 8 or 9 columns left, or n < 6
    case 9:
      Columns<R, 5, kPartial>(a, lda, b, ldb, c, ldc, k, row0, last, j);
      Columns<R, 4, kPartial>(a, lda, b, ldb, c, ldc, k, row0, last, j + 5);
      break;
    case 8:
      Columns<R, 4, kPartial>(a, lda, b, ldb, c, ldc, k, row0, last, j);
      Columns<R, 4, kPartial>(a, lda, b, ldb, c, ldc, k, row0, last, j + 4);
      break;
    case 7:
      Columns<R, 4, kPartial>(a, lda, b, ldb, c, ldc, k, row0, last, j);
      Columns<R, 3, kPartial>(a, lda, b, ldb, c, ldc, k, row0, last, j + 4);
      break;
    case 5: Columns<R, 5, kPartial>(a, lda, b, ldb, c, ldc, k, row0, last, j); break;
    case 4: Columns<R, 4, kPartial>(a, lda, b, ldb, c, ldc, k, row0, last, j); break;
    case 3: Columns<R, 3, kPartial>(a, lda, b, ldb, c, ldc, k, row0, last, j); break;
    case 2: Columns<R, 2, kPartial>(a, lda, b, ldb, c, ldc, k, row0, last, j); break;
    case 1: Columns<R, 1, kPartial>(a, lda, b, ldb, c, ldc, k, row0, last, j); break;
    default: break;
  }
}

// A row block whose last tile is full runs without masks; only the product's last block can be partial.
template <int R>
EQUIDIFF_SIMD_TARGET void RowBlock(const float* a, int lda, const float* b, int ldb, float* c, int ldc, int m, int k,
                                   int n, int row0) {
  if (row0 + Simd::kLanes * R <= m) RowBlock<R, false>(a, lda, b, ldb, c, ldc, m, k, n, row0);
  else RowBlock<R, true>(a, lda, b, ldb, c, ldc, m, k, n, row0);
}

// Row blocks of kTiles vectors, then one block of the tiles left (fewer than kTiles).
EQUIDIFF_SIMD_TARGET void BlockedGemm(const float* a, int lda, const float* b, int ldb, float* c, int ldc, int m,
                                      int k, int n) {
  constexpr int T = Simd::kTiles;
  const int tiles = (m + Simd::kLanes - 1) / Simd::kLanes;
  int t = 0;
  for (; t + T <= tiles; t += T) RowBlock<T>(a, lda, b, ldb, c, ldc, m, k, n, t * Simd::kLanes);
  const int row0 = t * Simd::kLanes;
  switch (tiles - t) {
    case 3: if constexpr (T > 3) RowBlock<3>(a, lda, b, ldb, c, ldc, m, k, n, row0); break;
    case 2: if constexpr (T > 2) RowBlock<2>(a, lda, b, ldb, c, ldc, m, k, n, row0); break;
    case 1: RowBlock<1>(a, lda, b, ldb, c, ldc, m, k, n, row0); break;
    default: break;
  }
}

}  // namespace

EQUIDIFF_SIMD_TARGET void EQUIDIFF_SIMD_GEMM(const float* a, int lda, const float* b, int ldb, float* c, int ldc, int m,
                                            int k, int n) {
  BlockedGemm(a, lda, b, ldb, c, ldc, m, k, n);
}
