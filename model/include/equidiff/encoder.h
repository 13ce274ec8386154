// Context encoder and neighbour memory tokens (docs/model.md#context-encoder and #memory-tokens): everything about a scene
// that does not depend on the sample or the diffusion step, computed once per scene.
#pragma once

#include <memory>
#include <vector>

#include "absl/status/statusor.h"
#include "equidiff/model_params.h"
#include "equidiff/scene.h"
#include "equidiff/scene_frame.h"

namespace equidiff {

struct Bf16SceneTokens;  // denoiser.h

struct SceneContext {
  // The frame the scene was encoded in (scene_frame.h): samples go back to the world through it.
  SceneFrame frame;
  // The target's heading frame as a noise rotation, read off its history in `frame`
  // (TargetNoiseFrame): identical numbers whatever the caller's frame.
  Eigen::Matrix2f noise_frame = Eigen::Matrix2f::Identity();
  Point now;                 // target position now, in `frame`
  int num_neighbours = 0;
  Vector c;                  // D, rotation invariant
  Matrix history;            // T x 2: target's history offsets / offset_scale
  Eigen::Vector2f last_offset;  // metres, for the constant-velocity residual
  // Scene halves of the (context, step) linear maps: W_context c.
  Vector fuse_in, fuse_out;
  std::vector<Vector> gates;        // per block, 2C
  // Per block, the memory tokens' keys and values. Keys are token-major, N x 2C (column d*C + i:
  // component d of channel i for every token) and values C x 2N (token j in columns 2j, 2j+1):
  // each head's slice of either is the A operand of a fixed-order GEMM over the scene's rows
  // (scores: tokens x channels; weighted values: channels x tokens; denoiser.cc).
  std::vector<Matrix> mem_kt, mem_z;
  // The same keys and values rounded to bf16, set by an engine whose precision is bf16
  // (PackSceneTokens in denoiser.h): its attention products over the tokens then run in bf16.
  // nullptr (an fp32 engine's contexts): those products run in fp32.
  std::shared_ptr<const Bf16SceneTokens> tokens_bf16;
};

// What the encoder computes from one vehicle's history alone: its motion offsets and its GRU
// state. Neither depends on which vehicle is the target (offsets are differences of
// consecutive points, taken in double), nor on which other vehicles are encoded with it (the
// GRU's products use the fixed-order kernel of gemm.h), so one encoding per agent can serve
// every target of a request, bit for bit the same as encoding each target's scene alone.
struct AgentEncoding {
  Matrix offsets;  // T x 2 metres, zero before the track's first offset
  Vector h;        // D: the GRU's final hidden state
};

// Encodes every track (2 .. history_len points each) in one batched GRU run.
std::vector<AgentEncoding> EncodeAgents(const ModelParams& params, const std::vector<const std::vector<Point>*>& tracks);

// The rest of the encoder for one scene, from its vehicles' encodings: GAT, memory tokens,
// per-block keys and values. `neighbours[j]` is the encoding of scene.neighbours[j].
SceneContext AssembleContext(const ModelParams& params, const Scene& scene, const AgentEncoding& target,
                             const std::vector<const AgentEncoding*>& neighbours);

// EncodeAgents over the scene's vehicles + AssembleContext. The scene must already have
// passed ValidateScene.
SceneContext EncodeScene(const ModelParams& params, const Scene& scene);

}  // namespace equidiff
