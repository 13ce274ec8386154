// Offline inference API: load a weights file once, then turn scenes into trajectory samples.
// Used by the tests, the benchmark, the evaluator and the server. Scenes are encoded once;
// their sample rows share one DiffusionBatch, and rows of later jobs join as earlier ones
// finish, so rows at different steps and of different samplers are batched together.
#pragma once

#include <map>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "equidiff/diffusion_batch.h"
#include "equidiff/model_params.h"
#include "equidiff/noise_frame.h"
#include "equidiff/precision.h"
#include "equidiff/scene.h"

namespace equidiff {

struct SamplerSpec {
  SamplerKind kind = SamplerKind::kDdpm;
  int ddim_steps = 20;  // used when kind == kDdim
};

struct SampleJob {
  Scene scene;
  int num_samples = 20;
  uint64_t seed = 0;  // sample i draws from the stream (seed, i)
  SamplerSpec sampler;
  // The frame the noise is drawn in (noise_frame.h): by default the target's heading frame,
  // as the server does, so a rotated scene gives exactly the rotated samples by itself.
  NoiseFrame noise_frame = NoiseFrame::kTargetHeading;
  // An explicit rotation of every world-frame noise draw (z -> z R) instead of noise_frame.
  bool rotate_noise = false;
  Eigen::Matrix2f noise_rotation = Eigen::Matrix2f::Identity();
};

// One target of a multi-target request, by index into the request's agent tracks: its own
// track and its neighbours' (as SelectNeighbourIndices picks them).
struct TargetRef {
  int agent = 0;
  std::vector<int> neighbours;
};

struct JobResult {
  // num_samples trajectories of future_len points each, world frame.
  std::vector<std::vector<Point>> samples;
};

struct EngineOptions {
  // The denoiser's products (precision.h). bf16 where the CPU lacks AVX512-BF16 (or
  // EQUIDIFF_DISABLE_BF16 is set) gives an fp32 engine and one warning in the log; int8 where it
  // lacks AVX512-VNNI a bf16 one.
  Precision precision = Precision::kFp32;
  // Compute in the caller's frame instead of each target's (scene_frame.h): only for the parity
  // tests against the PyTorch twin, which computes in the caller's frame.
  bool world_frame = false;
};

class Engine {
 public:
  static absl::StatusOr<std::unique_ptr<Engine>> Load(const std::string& weights_path, const EngineOptions& options = {});
  static absl::StatusOr<std::unique_ptr<Engine>> FromFile(SafetensorsFile file, const EngineOptions& options = {});

  const ModelConfig& config() const { return params_.config; }
  const ModelParams& params() const { return params_; }
  // The precision this engine runs, after the fallback.
  Precision precision() const;
  // For every DiffusionBatch made from this engine (nullptr for fp32; with int8_blocks for
  // int8): DiffusionBatch(params(), rows, threads, bf16_weights()) runs at precision().
  const Bf16DenoiserWeights* bf16_weights() const { return bf16_.get(); }
  const std::map<std::string, std::string>& metadata() const { return metadata_; }

  absl::StatusOr<Schedule> MakeSchedule(const SamplerSpec& spec) const;
  // A scene's context for this engine's batches (a bf16 engine's carries its tokens in bf16).
  absl::StatusOr<SceneContext> Encode(const Scene& scene) const;
  // Every target's scene, each in its own compute frame, in one batched GRU run: the same
  // contexts, bit for bit, as Encode on each target's scene.
  absl::StatusOr<std::vector<SceneContext>> EncodeTargets(const std::vector<std::vector<Point>>& agents,
                                                          const std::vector<TargetRef>& targets) const;

  // Runs every job with at most `max_rows` sample rows in flight, each step's rows split
  // across `threads` threads. Neither setting changes any result.
  absl::StatusOr<std::vector<JobResult>> Run(const std::vector<SampleJob>& jobs, int max_rows = 320,
                                             int threads = 1) const;

 private:
  void PackTokens(SceneContext& ctx) const;  // a bf16 engine's tokens for its attention products

  ModelParams params_;
  std::unique_ptr<const Bf16DenoiserWeights> bf16_;  // packed once, shared by every batch
  bool world_frame_ = false;                          // EngineOptions::world_frame
  std::map<std::string, std::string> metadata_;
};

}  // namespace equidiff
