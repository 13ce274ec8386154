// Context encoder and neighbour memory tokens (MODEL.md §2 and §4): everything about a scene
// that does not depend on the sample or the diffusion step, computed once per scene.
#pragma once

#include <vector>

#include "absl/status/statusor.h"
#include "equidiff/model_params.h"
#include "equidiff/scene.h"

namespace equidiff {

struct SceneContext {
  Point now;                 // target position now, world frame
  int num_neighbours = 0;
  Vector c;                  // D, rotation invariant
  Matrix history;            // T x 2: target's history offsets / offset_scale
  Eigen::Vector2f last_offset;  // metres, for the constant-velocity residual
  // Scene halves of the (context, step) linear maps: W_context c.
  Vector fuse_in, fuse_out;
  std::vector<Vector> gates;        // per block, 2C
  std::vector<Matrix> mem_k, mem_z; // per block, C x 2N (token j in columns 2j, 2j+1)
};

// Runs the GRU of every vehicle once, the GAT, and the memory tokens' keys and values.
// The scene must already have passed ValidateScene.
SceneContext EncodeScene(const ModelParams& params, const Scene& scene);

}  // namespace equidiff
