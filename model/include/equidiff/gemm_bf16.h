// C = W * B in bf16 with fp32 accumulation (AVX512-BF16 vdpbf16ps), the bf16 counterpart of
// gemm.h for the denoiser's channel-mixing maps. W is rounded to bf16 once (PackedBf16, made when
// the engine is built); each call rounds B's columns to bf16. Every output element is one fp32
// accumulator that takes the k-pairs p = 0, 1, ... in order, one vdpbf16ps each, the same
// instruction sequence wherever its column sits and however many columns there are, so a
// sample's result is bit-identical alone or in any batch, as with the fp32 kernel.
//
// Call GemmBf16 only where CpuHasBf16() (the engine resolves the precision: precision.h). The
// code is compiled for AVX512-BF16 by function attributes only, so binaries stay portable.
#pragma once

#include <cstdint>
#include <memory>

namespace equidiff {

// W (m x k) rounded to bf16 and interleaved over k: the 32-bit lane (p, i), at p * padded_rows()
// + i, holds bf16(W(i, 2p)) in its low half and bf16(W(i, 2p + 1)) in its high half, the pair
// vdpbf16ps multiplies. Rows are padded with zeros to a multiple of 16 (one zmm of fp32 lanes),
// an odd k with a zero column, so the padding adds exact zeros.
class PackedBf16 {
 public:
  PackedBf16() = default;
  // Column-major W with leading dimension ldw.
  PackedBf16(const float* w, int ldw, int m, int k);

  int rows() const { return m_; }
  int cols() const { return k_; }
  int pairs() const { return (k_ + 1) / 2; }
  int padded_rows() const { return m_pad_; }
  const uint32_t* data() const { return data_.get(); }

 private:
  struct Free {
    void operator()(uint32_t* p) const;
  };
  int m_ = 0, k_ = 0, m_pad_ = 0;
  std::unique_ptr<uint32_t[], Free> data_;  // 64-byte aligned: every tile load is one cache line
};

// Whether the CPU (and OS) support AVX512-BF16.
bool CpuHasBf16();

// Round to nearest even, float -> bf16 bits (how the weights are rounded; NaN is not expected).
uint16_t ToBf16(float f);
float FromBf16(uint16_t h);

// uint32 elements of scratch GemmBf16 needs for an inner dimension of k (any n).
int GemmBf16ScratchSize(int k);

// C (w.rows() x n, column-major, ldc) = W * B for B (w.cols() x n, column-major, ldb), with B
// rounded to bf16 into `scratch` (GemmBf16ScratchSize(w.cols()) elements). Any n >= 0.
void GemmBf16(const PackedBf16& w, const float* b, int ldb, float* c, int ldc, int n, uint32_t* scratch);

}  // namespace equidiff
