#include "equidiff/gemm.h"

namespace equidiff {
namespace {

constexpr int kRowBlock = 32;  // rows of C accumulated in registers per column pair

// Up to kRows rows of C for two columns. The k loop runs in order, so every element's sum
// has the same order in every call; the compiler vectorises across rows.
template <int kRows>
inline void Block(const float* a, int lda, const float* b0, const float* b1, float* c0, float* c1,
                  int rows, int k) {
  float acc0[kRows] = {}, acc1[kRows] = {};
  for (int p = 0; p < k; ++p) {
    const float* ap = a + static_cast<long>(p) * lda;
    const float x0 = b0[p], x1 = b1[p];
    for (int i = 0; i < (kRows == kRowBlock ? kRows : rows); ++i) {
      acc0[i] += ap[i] * x0;
      acc1[i] += ap[i] * x1;
    }
  }
  for (int i = 0; i < rows; ++i) {
    c0[i] = acc0[i];
    c1[i] = acc1[i];
  }
}

}  // namespace

__attribute__((target_clones("avx512f", "arch=haswell", "default")))
void Gemm(const float* a, int lda, const float* b, int ldb, float* c, int ldc, int m, int k, int n) {
  for (int j = 0; j < n; j += 2) {
    const float* b0 = b + static_cast<long>(j) * ldb;
    const float* b1 = b0 + ldb;
    float* c0 = c + static_cast<long>(j) * ldc;
    float* c1 = c0 + ldc;
    int i = 0;
    for (; i + kRowBlock <= m; i += kRowBlock)
      Block<kRowBlock>(a + i, lda, b0, b1, c0 + i, c1 + i, kRowBlock, k);
    if (i < m) Block<kRowBlock + 1>(a + i, lda, b0, b1, c0 + i, c1 + i, m - i, k);
  }
}

}  // namespace equidiff
