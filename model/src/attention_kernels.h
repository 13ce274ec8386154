// One head's attention over [self; memory tokens] for one sample row (docs/model.md#denoiser):
// scores, softmax and weighted sum, as kernels built per instruction set (cpu_dispatch.h). Each
// output element is summed in a fixed order that does not
// depend on the batch, so a row's result is the same alone or batched.
#pragma once

namespace equidiff {

struct HeadScoresArgs {
  const float *qx, *qy;        // the row's query, this head's g channels, x and y components
  const float *kx, *ky;        // the row's own key, same layout
  const float *tokens_kx, *tokens_ky;  // memory keys token-major: channel i's n tokens at [i * n]
  int g, n;
  float scale;
  float* scores;  // out: 1 + n (self first)
};

// scores[0] = <q, k_self> * scale, scores[1 + j] = <q, K_j> * scale (Frobenius over g x 2).
void HeadScores(const HeadScoresArgs& a);

struct HeadSoftmaxArgs {
  float* w;   // in: scores; out: their softmax. Holds count rounded up to a multiple of 8 floats.
  int count;  // >= 1
};

// w = exp(w - max w) / sum exp(w - max w) over the first count entries.
void HeadSoftmax(const HeadSoftmaxArgs& a);

struct HeadValuesArgs {
  const float* weights;         // 1 + n softmax weights (self first)
  const float *zx, *zy;         // the row's own value, this head's g channels
  const float* tokens_z;        // memory values channel-major: token j's x at [2j * ldz], y at [(2j+1) * ldz]
  int ldz, g, n;
  float *outx, *outy;           // out: g each
};

// out = weights[0] z_self + sum_j weights[1 + j] Z_j, accumulated j = 0, 1, ...
void HeadValues(const HeadValuesArgs& a);

}  // namespace equidiff
