// The denoiser eps_theta(Y_k, k; scene) of docs/model.md#denoiser, batched over sample rows that may come
// from different scenes and sit at different diffusion steps. Run takes the rows in passes of
// up to kChunkRows; within a pass, row r's C x 2 vector feature occupies columns 2r and 2r+1 of
// each C x 2R workspace, so every channel-mixing map of the pass's rows is one GEMM. All
// workspaces are allocated in the constructor: Run never allocates.
#pragma once

#include <memory>
#include <vector>

#include "equidiff/encoder.h"
#include "equidiff/gemm_bf16.h"
#include "equidiff/gemm_int8.h"
#include "equidiff/model_params.h"

namespace equidiff {

struct DenoiseRow {
  const SceneContext* ctx;
  int k;           // diffusion step, 0 .. K-1
  const float* y;  // future_len x 2 noisy normalised future, row-major
  float* eps;      // future_len x 2 output
};

// The denoiser's channel-mixing maps rounded to bf16 and packed for gemm_bf16.h, made once per
// engine (docs/precision.md). With Bf16SceneTokens these and the attention's products over the
// memory tokens are the products that run in bf16: the norms, the self term and softmax of the
// attention, VNReLU, the gates and the context fusion stay fp32. An int8 engine also packs the
// blocks' square maps for gemm_int8.h (int8_blocks), which then run in int8 instead.
struct Bf16DenoiserWeights {
  struct Block {
    PackedBf16 w_qkz, w_o, w_1u, w_2;
  };
  struct Int8Block {
    PackedInt8 w_qkz, w_o, w_1u, w_2;
  };
  PackedBf16 lift, out;
  std::vector<Block> blocks;
  std::vector<Int8Block> int8_blocks;  // empty for bf16
  static std::unique_ptr<const Bf16DenoiserWeights> Pack(const ModelParams& params, bool with_int8 = false);
};

// One scene's memory tokens packed for gemm_bf16.h, made once per scene by a bf16 engine. Entry
// TokenIndex(block, head, d) holds one head's slice of block `block`, component d (0: x, 1: y):
// keys n x g (the A operand of the scores), values g x n (the A operand of the weighted values).
struct Bf16SceneTokens {
  std::vector<PackedBf16> keys, values;
  static int TokenIndex(int block, int heads, int head, int d) { return (block * heads + head) * 2 + d; }
};
// nullptr for a scene without neighbours (no tokens).
std::shared_ptr<const Bf16SceneTokens> PackSceneTokens(const ModelConfig& config, const SceneContext& ctx);

class Denoiser {
 public:
  // With `bf16` (which must outlive the denoiser) its products run in bf16, and the blocks'
  // square maps in int8 where it holds int8_blocks; only pass it where CpuHasBf16() (and
  // CpuHasVnni() for int8_blocks: the engine decides, precision.h). nullptr: fp32.
  Denoiser(const ModelParams& params, int max_rows, const Bf16DenoiserWeights* bf16 = nullptr);
  int max_rows() const { return max_rows_; }
  // rows.size() <= max_rows(). Each row's result depends only on that row's inputs.
  void Run(const DenoiseRow* rows, int count);

 private:
  // Rows per pass through the network. A pass's activations (about 10.5 C floats per column, two
  // columns per row: 340 KiB at 32 rows for C = 128) stay in L2 from one layer to the next; a
  // pass over every row of a large batch (14 MiB at 1,280 rows) left each layer reading the
  // previous one's output from L3.
  static constexpr int kChunkRows = 32;
  int PassEnd(const DenoiseRow* rows, int r0, int count) const;
  void RunChunk(const DenoiseRow* rows, int count);
  void VnLayerNorm(const Vector& gamma, const Vector& beta, int cols);
  void Attention(int block, const DenoiseRow* rows, int count);
  // One head of Attention for rows [r0, r0 + cols), which share one scene's memory tokens: its
  // softmax weights (into scores_), then the weighted values (into att_).
  void SceneHead(int block, const SceneContext& ctx, int head, int r0, int cols);
  void HeadWeights(int block, const SceneContext& ctx, int head, int r0, int cols);
  void HeadValues(int block, const SceneContext& ctx, int head, int r0, int cols);
  // The scene's bf16 tokens where this denoiser runs bf16 and the engine packed them, else nullptr.
  const Bf16SceneTokens* Bf16Tokens(const SceneContext& ctx) const;
  void VnRelu(int cols);
  void AddGatedBranch(int block, int branch, const DenoiseRow* rows, int count);
  // out = w * in over `cols` columns: the int8 kernel with w's packed copy wi, else the bf16 one
  // with wb, else the fp32 one.
  void Mix(const Matrix& w, const PackedBf16* wb, const Matrix& in, Matrix& out, int cols,
           const PackedInt8* wi = nullptr);
  // Block l's int8 weights where this denoiser runs int8, else nullptr.
  const Bf16DenoiserWeights::Int8Block* Int8Weights(int block) const;

  const ModelParams& p_;
  const Bf16DenoiserWeights* bf16_;
  int max_rows_;
  int chunk_rows_;  // min(max_rows, kChunkRows): the workspaces' width in rows
  std::vector<uint32_t> bf16_scratch_;  // one pass of activation columns as bf16 pairs
  std::vector<uint32_t> int8_scratch_;  // ... or as int8 codes and their scales
  Matrix xin_, x_, xt_, qkz_, att_, tmp_, q1u_, relu_, e_;
  // Per head, for the rows of one scene: scores_ column j holds row j's [self; tokens] scores and
  // then their softmax (rows rounded up to 16 for the softmax kernel); token_x_/token_y_ the
  // tokens' scores from the x and y halves.
  Matrix scores_, token_x_, token_y_;
  Vector gate_;    // C: one row's branch gate
};

}  // namespace equidiff
