// The model's input (docs/model.md#scene): a target's 15-point history and its neighbours' histories,
// in any world frame, at 0.2 s spacing, all ending "now". Positions are double so that large
// world coordinates (UTM, state plane) lose nothing before the scene is centred on the target.
#pragma once

#include <vector>

#include "absl/status/status.h"
#include "equidiff/config.h"

namespace equidiff {

struct Point {
  double x = 0, y = 0;
};

struct Scene {
  std::vector<Point> target;                   // exactly history_len points, oldest first
  std::vector<std::vector<Point>> neighbours;  // each 2 .. history_len points, ending now
};

// Checks lengths, counts and finiteness; the message names the offending field.
absl::Status ValidateScene(const Scene& scene, const ModelConfig& config);

// Neighbour selection shared by the dataset builder and the server: of the candidate tracks
// (each ending now), those whose position now is within config.neighbour_radius of the
// target's, nearest first, at most config.max_neighbours. Ties keep candidate order.
std::vector<std::vector<Point>> SelectNeighbours(const std::vector<Point>& target,
                                                 const std::vector<std::vector<Point>>& candidates,
                                                 const ModelConfig& config);
// The same selection as indices into `candidates`, for callers that share per-agent work
// (the server encodes each agent's history once per request, whichever targets it is near).
std::vector<int> SelectNeighbourIndices(const std::vector<Point>& target,
                                        const std::vector<std::vector<Point>>& candidates,
                                        const ModelConfig& config);

}  // namespace equidiff
