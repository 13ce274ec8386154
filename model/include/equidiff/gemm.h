// C = A * B for the denoiser's channel-mixing maps, with a fixed order of summation for every
// output element: C(i, j) = sum_k A(i, k) B(k, j) accumulated k = 0, 1, ... whatever the
// number of columns and wherever column j sits. That is what makes a sample's result
// bit-identical whether it is computed alone or in a batch of 1280 rows. OpenBLAS does not
// give that: measured here, a column's result changed with its position in the product, even
// with every call padded to the same 64-column shape. The kernel is compiled for several
// instruction sets (AVX-512, AVX2 + FMA, baseline) and picked at run time, so binaries stay portable.
#pragma once

namespace equidiff {

// Column-major A (m x k, leading dim lda), B (k x n, ldb), C (m x n, ldc); m, n >= 1.
void Gemm(const float* a, int lda, const float* b, int ldb, float* c, int ldc, int m, int k, int n);

}  // namespace equidiff
