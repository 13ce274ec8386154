// Model configuration (docs/model.md#configuration): every number the forward pass needs. It travels in
// the weights file's metadata, so the engine always builds the model that was trained.
#pragma once

#include <string>

#include "absl/status/statusor.h"
#include "equidiff/calibration.h"

namespace equidiff {

enum class Variant { kEquiDiff, kNoGat /* EquiDiff-Ctx */, kFlat /* EquiDiff-Eq */ };
enum class Parameterisation { kOffsets, kCvResidual };

inline constexpr int kGatEdgeFeatures = 5;

struct ModelConfig {
  Variant variant = Variant::kEquiDiff;
  int hidden_dim = 128;  // D
  int channels = 128;    // C
  int blocks = 4;        // L
  int heads = 4;         // H
  int gat_heads = 4;     // P
  int history_len = 15;  // T_h
  int future_len = 25;   // T_f
  int max_neighbours = 32;
  double neighbour_radius = 50.0;
  double dt = 0.2;
  int diffusion_steps = 200;  // K
  double beta_start = 1e-4;
  double beta_end = 5e-2;
  double length_scale = 10.0;
  double offset_scale = 2.0;
  double future_scale = 2.0;
  double speed_scale = 15.0;
  Parameterisation parameterisation = Parameterisation::kOffsets;
  double norm_eps = 0.1;
  double layernorm_eps = 1e-5;
  double vnrelu_eps = 1e-6;
  double min_speed = 0.1;
  int step_embed_dim = 64;
  // Invariant edge geometry in the GAT (docs/model.md#gat-edge-geometry): 0 = the paper's GAT, kGatEdgeFeatures =
  // distance, longitudinal and lateral offset, relative velocity of each neighbour. Optional in
  // the file (weights written before it existed are the paper's GAT).
  int gat_edges = 0;
  double gat_heading_eps = 1.0;  // metres: safe norm of the target's 1 s displacement
  // Not part of the 'config' entry: the weights' 'calibration' metadata (calibration.h), read by
  // Engine::FromFile; the identity when the file has none (ParseModelConfig leaves it so).
  Calibration calibration;

  int history_offsets() const { return history_len - 1; }
  int input_rows() const { return future_len + history_offsets(); }
};

// Parses the JSON object written by training/equidiff/config.py. Unknown or missing keys,
// wrong types and inconsistent values are errors naming the key.
absl::StatusOr<ModelConfig> ParseModelConfig(const std::string& json_text);

std::string VariantName(Variant v);

}  // namespace equidiff
