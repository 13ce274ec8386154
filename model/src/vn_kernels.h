// The vector-neuron element-wise layers of the denoiser (docs/model.md#denoiser) for one
// sample row's C x 2 feature, and the gated residual add, built per instruction set
// (cpu_dispatch.h). Each output depends only on its
// own row, in a fixed order, so batching stays bit-identical.
#pragma once

namespace equidiff {

struct VnLayerNormArgs {
  const float *vx, *vy;          // the row's C channels, x and y components
  const float *gamma, *beta;     // C each
  int c;
  float eps2, ln_eps;            // norm_eps^2 and the layer norm's epsilon
  float *ox, *oy;                // out: C each (may not alias the inputs)
};

// o = V / n * LayerNorm(n), n_i = sqrt(|V_i|^2 + eps2): the norms' mean and variance summed in
// eight lanes, then the lanes in order.
void VnLayerNormRow(const VnLayerNormArgs& a);

struct VnReluArgs {
  const float *qx, *qy, *kx, *ky;  // q = W_1 V and k = U V, C channels each
  int c;
  float eps;
  float *ox, *oy;
};

// o = q where <q, k> >= 0, else q - <q, k> / (|k|^2 + eps) k.
void VnReluRow(const VnReluArgs& a);

struct GatedAddArgs {
  const float* gate;  // C: the branch's gate for these columns' scene and step
  const float* in;    // the branch's output, column j at in + j * ld
  float* out;         // the residual stream, column j at out + j * ld
  int c, ld, cols;
};

// out(:, j) += gate * in(:, j) for j < cols, element-wise (one fused multiply-add where the CPU has it).
void GatedAdd(const GatedAddArgs& a);

}  // namespace equidiff
