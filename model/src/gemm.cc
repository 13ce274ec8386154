#include "equidiff/gemm.h"

namespace equidiff {
namespace {

constexpr int kRowBlock = 32;  // rows of C accumulated in registers per column group
constexpr int kCols = 4;       // columns per group

// Up to kRows rows of C for four columns, given by pointers. The k loop runs in order and every
// element has its own accumulator, so each element's sum has the same order in every call.
// Every column goes through this one block (a last pair is passed twice), so the compiler's
// choice of fused multiply-adds is the same for every column wherever it sits in the product;
// a separate two-column block was measured to round differently. Four columns give eight
// independent accumulators per k on AVX-512 (a pair was latency bound) and halve A's loads.
template <int kRows>
inline void Block(const float* a, int lda, const float* const* b, float* const* c, int rows, int k) {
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

}  // namespace

__attribute__((target_clones("avx512f", "arch=haswell", "default")))
void Gemm(const float* a, int lda, const float* b, int ldb, float* c, int ldc, int m, int k, int n) {
  for (int j = 0; j < n; j += kCols) {
    // A last pair of columns (n is even) fills the group twice; both copies write equal values.
    const int j2 = j + 2 < n ? j + 2 : j;
    const float* bs[kCols] = {b + static_cast<long>(j) * ldb, b + static_cast<long>(j + 1) * ldb,
                              b + static_cast<long>(j2) * ldb, b + static_cast<long>(j2 + 1) * ldb};
    float* cs[kCols] = {c + static_cast<long>(j) * ldc, c + static_cast<long>(j + 1) * ldc,
                        c + static_cast<long>(j2) * ldc, c + static_cast<long>(j2 + 1) * ldc};
    int i = 0;
    for (; i + kRowBlock <= m; i += kRowBlock) {
      const float* bi[kCols] = {bs[0], bs[1], bs[2], bs[3]};
      float* ci[kCols] = {cs[0] + i, cs[1] + i, cs[2] + i, cs[3] + i};
      Block<kRowBlock>(a + i, lda, bi, ci, kRowBlock, k);
    }
    if (i < m) {
      float* ci[kCols] = {cs[0] + i, cs[1] + i, cs[2] + i, cs[3] + i};
      Block<kRowBlock + 1>(a + i, lda, bs, ci, m - i, k);
    }
  }
}

}  // namespace equidiff
