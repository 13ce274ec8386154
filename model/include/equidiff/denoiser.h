// The denoiser eps_theta(Y_k, k; scene) of docs/model.md#denoiser, batched over sample rows that may come
// from different scenes and sit at different diffusion steps. Row r's C x 2 vector feature
// occupies columns 2r and 2r+1 of each C x 2R workspace, so every channel-mixing map of all
// rows is one GEMM. All workspaces are allocated in the constructor: Run never allocates.
#pragma once

#include <memory>
#include <vector>

#include "equidiff/encoder.h"
#include "equidiff/gemm_bf16.h"
#include "equidiff/model_params.h"

namespace equidiff {

struct DenoiseRow {
  const SceneContext* ctx;
  int k;           // diffusion step, 0 .. K-1
  const float* y;  // future_len x 2 noisy normalised future, row-major
  float* eps;      // future_len x 2 output
};

// The denoiser's channel-mixing maps rounded to bf16 and packed for gemm_bf16.h, made once per
// engine (docs/precision.md). Only these products run in bf16: the norms, the attention over the
// memory tokens, VNReLU, the gates and the context fusion stay fp32.
struct Bf16DenoiserWeights {
  struct Block {
    PackedBf16 w_qkz, w_o, w_1u, w_2;
  };
  PackedBf16 lift, out;
  std::vector<Block> blocks;
  static std::unique_ptr<const Bf16DenoiserWeights> Pack(const ModelParams& params);
};

class Denoiser {
 public:
  // With `bf16` (which must outlive the denoiser) its products run in bf16; only pass it where
  // CpuHasBf16() (the engine decides: precision.h). nullptr: fp32.
  Denoiser(const ModelParams& params, int max_rows, const Bf16DenoiserWeights* bf16 = nullptr);
  int max_rows() const { return max_rows_; }
  // rows.size() <= max_rows(). Each row's result depends only on that row's inputs.
  void Run(const DenoiseRow* rows, int count);

 private:
  void VnLayerNorm(const Vector& gamma, const Vector& beta, int cols);
  void Attention(int block, const DenoiseRow* rows, int count);
  // One head of Attention for rows [r0, r0 + cols), which share one scene's memory tokens: its
  // softmax weights (into scores_), then the weighted values (into att_).
  void SceneHead(int block, const SceneContext& ctx, int head, int r0, int cols);
  void HeadWeights(int block, const SceneContext& ctx, int head, int r0, int cols);
  void HeadValues(int block, const SceneContext& ctx, int head, int r0, int cols);
  void VnRelu(int cols);
  // out = w * in over `cols` columns: the fp32 kernel, or the bf16 one with w's packed copy wb.
  void Mix(const Matrix& w, const PackedBf16* wb, const Matrix& in, Matrix& out, int cols);

  const ModelParams& p_;
  const Bf16DenoiserWeights* bf16_;
  int max_rows_;
  std::vector<uint32_t> bf16_scratch_;  // one pass of activation columns as bf16 pairs
  Matrix xin_, x_, xt_, qkz_, att_, tmp_, q1u_, relu_, e_;
  // Per head, for the rows of one scene: scores_ column j holds row j's [self; tokens] scores and
  // then their softmax (rows rounded up to 8 for the softmax kernel); token_x_/token_y_ the
  // tokens' scores from the x and y halves, value_x_/value_y_ the tokens' weighted values.
  Matrix scores_, token_x_, token_y_, value_x_, value_y_;
  Vector gate_;    // C: one row's branch gate
};

}  // namespace equidiff
