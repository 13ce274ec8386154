// The denoiser eps_theta(Y_k, k; scene) of docs/model.md#denoiser, batched over sample rows that may come
// from different scenes and sit at different diffusion steps. Row r's C x 2 vector feature
// occupies columns 2r and 2r+1 of each C x 2R workspace, so every channel-mixing map of all
// rows is one GEMM. All workspaces are allocated in the constructor: Run never allocates.
#pragma once

#include <vector>

#include "equidiff/encoder.h"
#include "equidiff/model_params.h"

namespace equidiff {

struct DenoiseRow {
  const SceneContext* ctx;
  int k;           // diffusion step, 0 .. K-1
  const float* y;  // future_len x 2 noisy normalised future, row-major
  float* eps;      // future_len x 2 output
};

class Denoiser {
 public:
  Denoiser(const ModelParams& params, int max_rows);
  int max_rows() const { return max_rows_; }
  // rows.size() <= max_rows(). Each row's result depends only on that row's inputs.
  void Run(const DenoiseRow* rows, int count);

 private:
  void VnLayerNorm(const Vector& gamma, const Vector& beta, int cols);
  void Attention(const BlockParams& blk, int block, const DenoiseRow* rows, int count);
  void VnRelu(int cols);

  const ModelParams& p_;
  int max_rows_;
  Matrix xin_, x_, xt_, qkz_, att_, tmp_, q1u_, relu_, e_;
  Vector scores_;  // (1 + max neighbours) per head
  Vector gate_;    // C: one row's branch gate
};

}  // namespace equidiff
