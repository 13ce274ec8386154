#include "equidiff/denoiser.h"

#include "equidiff/gemm.h"

#include "attention_kernels.h"
#include "vn_kernels.h"

#include <algorithm>
#include <cmath>

namespace equidiff {
namespace {

// out = w * in over the first `cols` columns, with the fixed-order kernel of gemm.h.
void Product(const Matrix& w, const Matrix& in, Matrix& out, int cols) {
  Gemm(w.data(), static_cast<int>(w.rows()), in.data(), static_cast<int>(in.rows()), out.data(),
       static_cast<int>(out.rows()), static_cast<int>(w.rows()), static_cast<int>(w.cols()), cols);
}

// ox += w * zx and oy += w * zy over g channels.
void AddScaled(float w, const float* __restrict zx, const float* __restrict zy, float* __restrict ox,
               float* __restrict oy, int g) {
  for (int i = 0; i < g; ++i) ox[i] += w * zx[i];
  for (int i = 0; i < g; ++i) oy[i] += w * zy[i];
}

template <typename Packed>
Packed PackMatrix(const Matrix& w) {
  return Packed(w.data(), static_cast<int>(w.rows()), static_cast<int>(w.rows()), static_cast<int>(w.cols()));
}

}  // namespace

std::unique_ptr<const Bf16DenoiserWeights> Bf16DenoiserWeights::Pack(const ModelParams& p, bool with_int8) {
  auto w = std::make_unique<Bf16DenoiserWeights>();
  w->lift = PackMatrix<PackedBf16>(p.lift);
  w->out = PackMatrix<PackedBf16>(p.out);
  for (const BlockParams& b : p.blocks) {
    w->blocks.push_back({PackMatrix<PackedBf16>(b.w_qkz), PackMatrix<PackedBf16>(b.w_o), PackMatrix<PackedBf16>(b.w_1u),
                         PackMatrix<PackedBf16>(b.w_2)});
    // The lift (C x 39) and the output map (25 x C) stay bf16: they carry under 1 % of the
    // multiply-adds, and quantising their mixed-scale inputs tripled int8's error (docs/int8.md).
    if (with_int8)
      w->int8_blocks.push_back({PackMatrix<PackedInt8>(b.w_qkz), PackMatrix<PackedInt8>(b.w_o),
                                PackMatrix<PackedInt8>(b.w_1u), PackMatrix<PackedInt8>(b.w_2)});
  }
  return w;
}

std::shared_ptr<const Bf16SceneTokens> PackSceneTokens(const ModelConfig& cfg, const SceneContext& ctx) {
  const int n = ctx.num_neighbours, c = cfg.channels, g = c / cfg.heads;
  if (n == 0) return nullptr;
  auto t = std::make_shared<Bf16SceneTokens>();
  for (size_t block = 0; block < ctx.mem_kt.size(); ++block)
    for (int head = 0; head < cfg.heads; ++head)
      for (int d = 0; d < 2; ++d) {
        const int o = d * c + head * g;  // the head's channels of component d
        t->keys.emplace_back(ctx.mem_kt[block].data() + static_cast<long>(o) * n, n, n, g);
        t->values.emplace_back(ctx.mem_z[block].data() + o, 2 * c, g, n);
      }
  return t;
}

Denoiser::Denoiser(const ModelParams& p, int max_rows, const Bf16DenoiserWeights* bf16)
    : p_(p), bf16_(bf16), max_rows_(max_rows), chunk_rows_(std::min(max_rows, kChunkRows)) {
  const ModelConfig& cfg = p.config;
  const int c = cfg.channels;
  if (bf16_)
    bf16_scratch_.resize(GemmBf16ScratchSize(std::max({cfg.input_rows(), c, cfg.max_neighbours})));
  if (bf16_ && !bf16_->int8_blocks.empty()) int8_scratch_.resize(GemmInt8ScratchSize(c));  // every int8 map has k = C
  const int w = 2 * chunk_rows_;
  xin_.resize(cfg.input_rows(), w);
  x_.resize(c, w);
  xt_.resize(c, w);
  qkz_.resize(3 * c, w);
  att_.resize(c, w);
  tmp_.resize(c, w);
  q1u_.resize(2 * c, w);
  relu_.resize(c, w);
  e_.resize(cfg.future_len, w);
  const int tokens = std::max(1, cfg.max_neighbours);
  scores_.resize((1 + cfg.max_neighbours + 15) / 16 * 16, chunk_rows_);  // HeadSoftmax works on whole lane groups
  token_x_.resize(tokens, chunk_rows_);
  token_y_.resize(tokens, chunk_rows_);
  gate_.resize(c);
}

// xt_ = VNLayerNorm(x_): V_c / n_c * LayerNorm(n)_c, n_c = sqrt(|V_c|^2 + eps_n^2) (vn_kernels).
void Denoiser::VnLayerNorm(const Vector& gamma, const Vector& beta, int cols) {
  const int c = p_.config.channels;
  const float eps2 = static_cast<float>(p_.config.norm_eps * p_.config.norm_eps);
  const float ln_eps = static_cast<float>(p_.config.layernorm_eps);
  for (int col = 0; col < cols; col += 2)
    VnLayerNormRow({&x_(0, col), &x_(0, col + 1), gamma.data(), beta.data(), c, eps2, ln_eps, &xt_(0, col),
                    &xt_(0, col + 1)});
}

// att_ = concat_h sum_s softmax_s(<Q_h, K_sh>_F / sqrt(2C/H)) Z_sh over s = self + neighbours.
// The rows of one scene share its memory tokens, so per head their scores against the tokens
// and the tokens' weighted values are products over all of those rows at once (the fixed-order
// GEMM: each row is a column, whose result does not depend on the others); the self terms and
// the softmax run per row (attention_kernels). Done row by row, every score was a chain of
// dependent multiply-adds and every row re-read the scene's keys.
void Denoiser::Attention(int block, const DenoiseRow* rows, int count) {
  for (int r0 = 0; r0 < count;) {
    int r1 = r0 + 1;
    while (r1 < count && rows[r1].ctx == rows[r0].ctx) ++r1;
    for (int h = 0; h < p_.config.heads; ++h) SceneHead(block, *rows[r0].ctx, h, r0, r1 - r0);
    r0 = r1;
  }
}

const Bf16SceneTokens* Denoiser::Bf16Tokens(const SceneContext& ctx) const {
  return bf16_ != nullptr ? ctx.tokens_bf16.get() : nullptr;
}

void Denoiser::SceneHead(int block, const SceneContext& ctx, int head, int r0, int cols) {
  HeadWeights(block, ctx, head, r0, cols);
  HeadValues(block, ctx, head, r0, cols);
}

// scores_ columns 0 .. cols-1 = softmax over [self; tokens] of rows r0 .. r0+cols-1, one head.
void Denoiser::HeadWeights(int block, const SceneContext& ctx, int head, int r0, int cols) {
  const int c = p_.config.channels, g = c / p_.config.heads, o = head * g, n = ctx.num_neighbours;
  const float scale = 1.0f / std::sqrt(2.0f * g);
  const int ld = static_cast<int>(qkz_.rows());
  const float* q = qkz_.data() + static_cast<long>(2 * r0) * ld;  // row r0's x column, then its y
  const int ldt = static_cast<int>(token_x_.rows());
  if (const Bf16SceneTokens* tb = n > 0 ? Bf16Tokens(ctx) : nullptr) {
    const int i = Bf16SceneTokens::TokenIndex(block, p_.config.heads, head, 0);
    GemmBf16(tb->keys[i], q + o, 2 * ld, token_x_.data(), ldt, cols, bf16_scratch_.data());
    GemmBf16(tb->keys[i + 1], q + ld + o, 2 * ld, token_y_.data(), ldt, cols, bf16_scratch_.data());
  } else if (n > 0) {
    // (n x g keys) * (g x cols queries), x half and y half; kt: channel i's n tokens at [i * n].
    const float* kt = ctx.mem_kt[block].data();
    Gemm(kt + static_cast<long>(o) * n, n, q + o, 2 * ld, token_x_.data(), ldt, n, g, cols);
    Gemm(kt + static_cast<long>(c + o) * n, n, q + ld + o, 2 * ld, token_y_.data(), ldt, n, g, cols);
  }
  for (int j = 0; j < cols; ++j) {
    const float* qx = q + static_cast<long>(2 * j) * ld;
    float* s = &scores_(0, j);
    SelfScore({qx + o, qx + ld + o, qx + c + o, qx + ld + c + o, g, scale, s});
    for (int t = 0; t < n; ++t) s[1 + t] = (token_x_(t, j) + token_y_(t, j)) * scale;
    HeadSoftmax({s, n + 1});
  }
}

// att_'s head slice for rows r0 .. r0+cols-1: the tokens' values weighted by scores_, written by
// the products straight into att_ (row j's x column 2(r0 + j), its y the next), plus the row's
// own value weighted by its self weight.
void Denoiser::HeadValues(int block, const SceneContext& ctx, int head, int r0, int cols) {
  const int c = p_.config.channels, g = c / p_.config.heads, o = head * g, n = ctx.num_neighbours;
  const int ld = static_cast<int>(qkz_.rows()), lda = static_cast<int>(att_.rows());
  float* out = att_.data() + static_cast<long>(2 * r0) * lda + o;
  const int lds = static_cast<int>(scores_.rows());
  if (const Bf16SceneTokens* tb = n > 0 ? Bf16Tokens(ctx) : nullptr) {
    const int i = Bf16SceneTokens::TokenIndex(block, p_.config.heads, head, 0);
    GemmBf16(tb->values[i], scores_.data() + 1, lds, out, 2 * lda, cols, bf16_scratch_.data());
    GemmBf16(tb->values[i + 1], scores_.data() + 1, lds, out + lda, 2 * lda, cols, bf16_scratch_.data());
  } else if (n > 0) {
    // (g x n values) * (n x cols weights), x and y; z: token j's x in column 2j, y in 2j + 1.
    const float* z = ctx.mem_z[block].data();
    Gemm(z + o, 2 * c, scores_.data() + 1, lds, out, 2 * lda, g, n, cols);
    Gemm(z + c + o, 2 * c, scores_.data() + 1, lds, out + lda, 2 * lda, g, n, cols);
  } else {
    for (int j = 0; j < 2 * cols; ++j) std::fill_n(out + static_cast<long>(j) * lda, g, 0.0f);  // only the self term
  }
  for (int j = 0; j < cols; ++j) {
    const float w0 = scores_(0, j);
    const float* zx = qkz_.data() + static_cast<long>(2 * (r0 + j)) * ld + 2 * c + o;  // the row's own value
    float* ox = out + static_cast<long>(2 * j) * lda;
    AddScaled(w0, zx, zx + ld, ox, ox + lda, g);
  }
}

// relu_ = VNReLU from q1u_ = [W_1 V; U V]: keep q where <q,k> >= 0, else drop its k part (vn_kernels).
void Denoiser::VnRelu(int cols) {
  const int c = p_.config.channels;
  const float eps = static_cast<float>(p_.config.vnrelu_eps);
  for (int col = 0; col < cols; col += 2)
    VnReluRow({&q1u_(0, col), &q1u_(0, col + 1), &q1u_(c, col), &q1u_(c, col + 1), c, eps, &relu_(0, col),
               &relu_(0, col + 1)});
}

// x_ += gate * tmp_ per row, the gate of branch `branch` (0 attention, 1 MLP) of block l being
// the scene's half plus the step's. The rows of a scene at one step share it: made once per run
// of such rows, and applied to the run's columns by one vector kernel (vn_kernels).
void Denoiser::AddGatedBranch(int l, int branch, const DenoiseRow* rows, int count) {
  const int c = p_.config.channels, ld = static_cast<int>(x_.rows());
  const Matrix& steps = p_.blocks[l].gate.step_table;
  for (int r0 = 0; r0 < count;) {
    int r1 = r0 + 1;
    while (r1 < count && rows[r1].ctx == rows[r0].ctx && rows[r1].k == rows[r0].k) ++r1;
    gate_ = rows[r0].ctx->gates[l].segment(branch * c, c) + steps.col(rows[r0].k).segment(branch * c, c);
    GatedAdd({gate_.data(), tmp_.data() + static_cast<long>(2 * r0) * ld, x_.data() + static_cast<long>(2 * r0) * ld, c,
              ld, 2 * (r1 - r0)});
    r0 = r1;
  }
}

void Denoiser::Mix(const Matrix& w, const PackedBf16* wb, const Matrix& in, Matrix& out, int cols,
                   const PackedInt8* wi) {
  const int ldb = static_cast<int>(in.rows()), ldc = static_cast<int>(out.rows());
  if (wi != nullptr) return GemmInt8(*wi, in.data(), ldb, out.data(), ldc, cols, int8_scratch_.data());
  if (wb == nullptr) return Product(w, in, out, cols);
  GemmBf16(*wb, in.data(), ldb, out.data(), ldc, cols, bf16_scratch_.data());
}

const Bf16DenoiserWeights::Int8Block* Denoiser::Int8Weights(int block) const {
  return bf16_ != nullptr && !bf16_->int8_blocks.empty() ? &bf16_->int8_blocks[block] : nullptr;
}

void Denoiser::Run(const DenoiseRow* rows, int count) {
  for (int r0 = 0; r0 < count;) {
    const int r1 = PassEnd(rows, r0, count);
    RunChunk(rows + r0, r1 - r0);
    r0 = r1;
  }
}

// End of the pass that starts at row r0: whole scenes while they fit in chunk_rows_, so a scene's
// memory tokens are read by one pass instead of two; a scene larger than a pass fills passes.
int Denoiser::PassEnd(const DenoiseRow* rows, int r0, int count) const {
  const int limit = std::min(count, r0 + chunk_rows_);
  int end = r0;
  while (end < limit) {
    int scene_end = end + 1;
    while (scene_end < count && rows[scene_end].ctx == rows[end].ctx) ++scene_end;
    if (scene_end > limit) return end > r0 ? end : limit;
    end = scene_end;
  }
  return end;
}

void Denoiser::RunChunk(const DenoiseRow* rows, int count) {
  const ModelConfig& cfg = p_.config;
  const int tf = cfg.future_len, th = cfg.history_offsets();
  const int w = 2 * count;

  // 1-2. X_in = [Y; O_0] scaled row-wise by the context fusion W_fi u + b_fi.
  for (int r = 0; r < count; ++r) {
    const DenoiseRow& row = rows[r];
    auto gain = row.ctx->fuse_in + p_.fuse_in.step_table.col(row.k);
    for (int t = 0; t < tf; ++t) {
      xin_(t, 2 * r) = row.y[2 * t] * gain[t];
      xin_(t, 2 * r + 1) = row.y[2 * t + 1] * gain[t];
    }
    for (int t = 0; t < th; ++t) {
      xin_(tf + t, 2 * r) = row.ctx->history(t, 0) * gain[tf + t];
      xin_(tf + t, 2 * r + 1) = row.ctx->history(t, 1) * gain[tf + t];
    }
  }
  // 3. Lift.
  Mix(p_.lift, bf16_ ? &bf16_->lift : nullptr, xin_, x_, w);
  // 4. Blocks.
  for (int l = 0; l < static_cast<int>(p_.blocks.size()); ++l) {
    const BlockParams& blk = p_.blocks[l];
    const Bf16DenoiserWeights::Block* bb = bf16_ ? &bf16_->blocks[l] : nullptr;
    const Bf16DenoiserWeights::Int8Block* bi = Int8Weights(l);
    VnLayerNorm(blk.ln1_gamma, blk.ln1_beta, w);
    Mix(blk.w_qkz, bb ? &bb->w_qkz : nullptr, xt_, qkz_, w, bi ? &bi->w_qkz : nullptr);
    Attention(l, rows, count);
    Mix(blk.w_o, bb ? &bb->w_o : nullptr, att_, tmp_, w, bi ? &bi->w_o : nullptr);
    AddGatedBranch(l, 0, rows, count);
    VnLayerNorm(blk.ln2_gamma, blk.ln2_beta, w);
    Mix(blk.w_1u, bb ? &bb->w_1u : nullptr, xt_, q1u_, w, bi ? &bi->w_1u : nullptr);
    VnRelu(w);
    Mix(blk.w_2, bb ? &bb->w_2 : nullptr, relu_, tmp_, w, bi ? &bi->w_2 : nullptr);
    AddGatedBranch(l, 1, rows, count);
  }
  // 5. Output and context fusion out.
  Mix(p_.out, bf16_ ? &bf16_->out : nullptr, x_, e_, w);
  for (int r = 0; r < count; ++r) {
    const DenoiseRow& row = rows[r];
    for (int t = 0; t < tf; ++t) {
      const float gain = row.ctx->fuse_out[t] + p_.fuse_out.step_table(t, row.k);
      row.eps[2 * t] = e_(t, 2 * r) * gain;
      row.eps[2 * t + 1] = e_(t, 2 * r + 1) * gain;
    }
  }
}

}  // namespace equidiff
