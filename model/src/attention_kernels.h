// The per-row parts of one head's attention over [self; memory tokens] (docs/model.md#denoiser):
// the self score and the softmax, as kernels built per instruction set (cpu_dispatch.h); the
// scores against a scene's tokens and their weighted values are fixed-order GEMMs over the
// scene's rows (denoiser.cc). Each output element is summed in a fixed order that does not
// depend on the batch, so a row's result is the same alone or batched.
#pragma once

namespace equidiff {

struct SelfScoreArgs {
  const float *qx, *qy;  // the row's query, one head's g channels, x and y components
  const float *kx, *ky;  // the row's own key, same layout
  int g;
  float scale;
  float* out;
};

// *out = <q, k_self> * scale (Frobenius over g x 2).
void SelfScore(const SelfScoreArgs& a);

struct HeadSoftmaxArgs {
  float* w;   // in: scores; out: their softmax. Holds count rounded up to a multiple of 16 floats.
  int count;  // >= 1
};

// w = exp(w - max w) / sum exp(w - max w) over the first count entries.
void HeadSoftmax(const HeadSoftmaxArgs& a);

}  // namespace equidiff
