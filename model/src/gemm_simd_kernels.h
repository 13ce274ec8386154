// The vector versions of gemm.h's fixed-order product, one per instruction set, written with
// intrinsics over one kernel (gemm_simd_block.h); gemm.cc picks one at run time.
#pragma once

namespace equidiff {

void GemmAvx512(const float* a, int lda, const float* b, int ldb, float* c, int ldc, int m, int k, int n);
void GemmAvx2(const float* a, int lda, const float* b, int ldb, float* c, int ldc, int m, int k, int n);

}  // namespace equidiff
