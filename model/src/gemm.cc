#include "equidiff/gemm.h"

#include "cpu_dispatch.h"
#include "gemm_simd_kernels.h"

namespace equidiff {
namespace {

constexpr int kCols = 4;  // columns per group

// Up to kRows rows of C for four columns, given by pointers (kRows = the row block, or kRowBlock + 1
// for a partial block of `rows` rows). The k loop runs in order and every
// element has its own accumulator, so each element's sum has the same order in every call.
// Every column goes through this one block (a last pair is passed twice), so the compiler's
// choice of fused multiply-adds is the same for every column wherever it sits in the product;
// a separate two-column block was measured to round differently. Four columns give eight
// independent accumulators per k on AVX-512 (a pair was latency bound) and halve A's loads.
template <int kRowBlock, int kRows>
__attribute__((always_inline)) inline void Block(const float* a, int lda, const float* const* b, float* const* c, int rows, int k) {
  float acc[kCols][kRows] = {};
  for (int p = 0; p < k; ++p) {
    const float* ap = a + static_cast<long>(p) * lda;
    const float x0 = b[0][p], x1 = b[1][p], x2 = b[2][p], x3 = b[3][p];
    for (int i = 0; i < (kRows == kRowBlock ? kRows : rows); ++i) {
      acc[0][i] += ap[i] * x0;
      acc[1][i] += ap[i] * x1;
      acc[2][i] += ap[i] * x2;
      acc[3][i] += ap[i] * x3;
    }
  }
  for (int j = 0; j < kCols; ++j)
    for (int i = 0; i < rows; ++i) c[j][i] = acc[j][i];
}

// The product for one row block: kRowBlock rows x kCols columns of accumulators must fit the
// vector registers, or the compiler spills them. The block size changes which elements share a
// pass, never an element's order of summation, so batching stays bit-identical.
template <int kRowBlock>
__attribute__((always_inline)) inline void GemmBlocked(const float* a, int lda, const float* b, int ldb, float* c, int ldc, int m, int k, int n) {
  for (int j = 0; j < n; j += kCols) {
    // Columns past the last fill the group with copies of it; every copy writes equal values.
    int col[kCols];
    for (int q = 0; q < kCols; ++q) col[q] = j + q < n ? j + q : n - 1;
    const float* bs[kCols] = {b + static_cast<long>(col[0]) * ldb, b + static_cast<long>(col[1]) * ldb,
                              b + static_cast<long>(col[2]) * ldb, b + static_cast<long>(col[3]) * ldb};
    float* cs[kCols] = {c + static_cast<long>(col[0]) * ldc, c + static_cast<long>(col[1]) * ldc,
                        c + static_cast<long>(col[2]) * ldc, c + static_cast<long>(col[3]) * ldc};
    int i = 0;
    for (; i + kRowBlock <= m; i += kRowBlock) {
      const float* bi[kCols] = {bs[0], bs[1], bs[2], bs[3]};
      float* ci[kCols] = {cs[0] + i, cs[1] + i, cs[2] + i, cs[3] + i};
      Block<kRowBlock, kRowBlock>(a + i, lda, bi, ci, kRowBlock, k);
    }
    if (i < m) {
      float* ci[kCols] = {cs[0] + i, cs[1] + i, cs[2] + i, cs[3] + i};
      Block<kRowBlock, kRowBlock + 1>(a + i, lda, bs, ci, m - i, k);
    }
  }
}

// The baseline version (SSE2: 16 xmm, 2 x 4 accumulators of 4 floats, no fused multiply-add).
// AVX2 and AVX-512 have intrinsics kernels (gemm_simd_block.h) that hold 2 x 6 and 4 x 6 vector
// accumulators, which this generic block does not reach through the compiler: on AVX-512 the
// products ran 2.1-2.5x as fast as this block compiled for it (docs/benchmarks.md), on AVX2 1.05-1.1x.
void GemmBaseline(const float* a, int lda, const float* b, int ldb, float* c, int ldc, int m, int k, int n) {
  GemmBlocked<8>(a, lda, b, ldb, c, ldc, m, k, n);
}

using GemmFn = void (*)(const float*, int, const float*, int, float*, int, int, int, int);

}  // namespace

void Gemm(const float* a, int lda, const float* b, int ldb, float* c, int ldc, int m, int k, int n) {
  static const GemmFn kernel = PickForCpu<GemmFn>(GemmAvx512, GemmAvx2, GemmBaseline);
  kernel(a, lda, b, ldb, c, ldc, m, k, n);
}

}  // namespace equidiff
