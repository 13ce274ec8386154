// PredictRequest (proto) -> validated model inputs: one Scene per target, with its neighbours
// chosen from the other agents by the model's SelectNeighbours. Every rejection is an
// INVALID_ARGUMENT whose message names the offending field.
#pragma once

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "equidiff/engine.h"
#include "equidiff/v1/equidiff.pb.h"

namespace equidiff::server {

struct Limits {
  int max_samples = 100;
  int max_agents = 256;
};

struct PreparedTarget {
  std::string id;
  Scene scene;     // the target's scene, as the offline engine would take it
  TargetRef ref;   // the same scene by index into PreparedRequest::agents (shared encoding)
  Point heading;
};

struct PreparedRequest {
  std::vector<std::vector<Point>> agents;  // every agent's last (up to) history_len points
  std::vector<PreparedTarget> targets;
  int samples = 20;
  uint64_t seed = 0;
  SamplerSpec sampler;
  bool return_samples = false;
  int snapshot_every = 20;
};

absl::StatusOr<PreparedRequest> ParseRequest(const v1::PredictRequest& request, const ModelConfig& config,
                                             const Limits& limits);

}  // namespace equidiff::server
