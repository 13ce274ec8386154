// The network's parameters as Eigen matrices, bound by name from a validated safetensors file
// and checked against the config: missing, extra or mis-shaped tensors are errors naming the
// tensor. Also holds what can be computed once at load time (stacked projections, per-step
// tables of the (context, step) gates' step half).
#pragma once

#include <vector>

#include "Eigen/Core"
#include "absl/status/statusor.h"
#include "equidiff/config.h"
#include "equidiff/safetensors.h"

namespace equidiff {

using Matrix = Eigen::MatrixXf;  // column-major
using Vector = Eigen::VectorXf;

struct GruParams {
  Matrix w_ih, w_hh;  // (3D x 2), (3D x D): gate order r, z, n as in torch.nn.GRUCell
  Vector b_ih, b_hh;
};

struct GatParams {
  std::vector<Matrix> w;  // P matrices D x D
  Matrix a;               // P x 2D
  Vector b;               // D
  std::vector<Matrix> e;  // P matrices D x kGatEdgeFeatures; empty without edge geometry
};

// A linear map of u = [c; tau_k]: split so the scene half is applied once per scene and the
// step half (plus bias) is tabulated once per k at load time.
struct ContextStepLinear {
  Matrix w_context;  // out x D
  Matrix step_table; // out x K: W_step tau_k + b for every k
};

struct BlockParams {
  Vector ln1_gamma, ln1_beta, ln2_gamma, ln2_beta;  // C
  Matrix w_qkz;  // 3C x C: [W_q; W_k; W_z] stacked so one GEMM serves all three
  Matrix w_k, w_z;  // C x C, for the per-scene memory tokens
  Matrix w_o;    // C x C
  Matrix w_1u;   // 2C x C: [W_1; U] of the VNReLU
  Matrix w_2;    // C x C
  ContextStepLinear gate;  // 2C outputs: a (first C), m (second C)
};

struct ModelParams {
  ModelConfig config;
  GruParams gru;
  GatParams gat;        // empty for EquiDiff-Ctx
  Matrix mem_gate_w;    // (T+1) x D
  Vector mem_gate_b;
  Matrix mem_proj;      // C x (T+1)
  ContextStepLinear fuse_in, fuse_out;
  Matrix lift;          // C x (T_f + T)
  std::vector<BlockParams> blocks;
  Matrix out;           // T_f x C
  Matrix step_embeddings;  // D x K: tau_k, kept for inspection and tests
};

absl::StatusOr<ModelParams> BindModelParams(const SafetensorsFile& file, const ModelConfig& config);

}  // namespace equidiff
