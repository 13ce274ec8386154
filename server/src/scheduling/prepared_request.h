// A validated request in model terms: every agent's track once, and each target by index into
// them (its neighbours as SelectNeighbourIndices picks them). No protobuf: the scheduler and
// the model see only this; request_parser.h turns the proto into it.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "equidiff/engine.h"

namespace equidiff::server {

struct Limits {
  int max_samples = 100;
  int max_agents = 256;
};

struct PreparedTarget {
  std::string id;
  TargetRef ref;  // the target's scene, by index into PreparedRequest::agents
  Point heading;
};

// An agent the request carried but the prediction does not use (request_parser.cc says when).
struct IgnoredAgent {
  std::string id;
  std::string reason;
};

struct PreparedRequest {
  std::vector<std::vector<Point>> agents;  // every agent's last (up to) history_len points
  std::vector<PreparedTarget> targets;
  int samples = 20;
  uint64_t seed = 0;
  SamplerSpec sampler;
  bool return_samples = false;
  // The spread calibration to apply to the samples before the statistics (calibration.h): the
  // weights', or the identity for a request with raw_samples.
  Calibration calibration;
  int snapshot_every = 20;
  std::vector<IgnoredAgent> ignored_agents;
};

}  // namespace equidiff::server
