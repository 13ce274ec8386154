// C = W * B in int8 with int32 accumulation (AVX512-VNNI vpdpbusd), for the denoiser blocks'
// square channel-mixing maps under --precision int8 (docs/precision.md). W is quantised once
// (PackedInt8: signed 8-bit, one scale per output channel); each call quantises B's columns to
// unsigned 8-bit with one scale per column (its largest magnitude maps to 127, stored offset by
// 128). The integer sums are exact, so every output element depends only on its own row of W and
// its own column of B: a sample's result is bit-identical alone or in any batch.
//
// Call GemmInt8 only where CpuHasVnni() (the engine resolves the precision: precision.h). The
// code is compiled for AVX512-VNNI by function attributes only, so binaries stay portable.
#pragma once

#include <cstdint>
#include <memory>

namespace equidiff {

// W (m x k) quantised per row and interleaved over k: the 32-bit lane (q, i), at q *
// padded_rows() + i, holds the signed bytes of W(i, 4q .. 4q + 3), the quad vpdpbusd multiplies.
// Row i's values are round(W(i, .) / scale(i)) with scale(i) = max |W(i, .)| / 127 (0 for a zero
// row). Rows are padded with zeros to a multiple of 16 and k to a multiple of 4.
class PackedInt8 {
 public:
  PackedInt8() = default;
  // Column-major W with leading dimension ldw.
  PackedInt8(const float* w, int ldw, int m, int k);

  int rows() const { return m_; }
  int cols() const { return k_; }
  int quads() const { return (k_ + 3) / 4; }
  int padded_rows() const { return m_pad_; }
  const uint32_t* data() const { return data_.get(); }
  // padded_rows() entries each: the row's scale, and 128 times the sum of its quantised values
  // (what the columns' +128 offset adds to every integer sum).
  const float* scales() const { return scales_.get(); }
  const int32_t* offsets() const { return offsets_.get(); }

 private:
  struct Free {
    void operator()(void* p) const;
  };
  int m_ = 0, k_ = 0, m_pad_ = 0;
  std::unique_ptr<uint32_t[], Free> data_;  // 64-byte aligned, as PackedBf16
  std::unique_ptr<float[], Free> scales_;
  std::unique_ptr<int32_t[], Free> offsets_;
};

// Whether the CPU (and OS) support AVX512-VNNI.
bool CpuHasVnni();

// The quantisation of one activation column, as GemmInt8 does it (the tests' reference): its
// scale is Int8ColumnMax / 127 (0 for a zero column), code(x) = 128 + round-to-nearest-even(x *
// (127 / max |x|)).
float Int8ColumnMax(const float* x, int k);
uint8_t Int8Code(float x, float max_abs);

// uint32 elements of scratch GemmInt8 needs for an inner dimension of k (any n).
int GemmInt8ScratchSize(int k);

// C (w.rows() x n, column-major, ldc) = W * B for B (w.cols() x n, column-major, ldb), with B
// quantised into `scratch` (GemmInt8ScratchSize(w.cols()) elements). Any n >= 0.
void GemmInt8(const PackedInt8& w, const float* b, int ldb, float* c, int ldc, int n, uint32_t* scratch);

}  // namespace equidiff
