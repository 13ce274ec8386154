// Scene files for the client: JSON with the agents of one request and, optionally, the ground
// truth of the targets' futures (for plots).
//   {"agents": [{"id": "7", "history": [[x, y], ...]}, ...],
//    "target_ids": ["7"],                       (optional; empty = every full history)
//    "truth": {"7": [[x, y], ... 25 points]}}   (optional)
#pragma once

#include <map>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "equidiff/scene.h"
#include "equidiff/v1/equidiff.pb.h"

namespace equidiff::client {

struct SceneFile {
  v1::PredictRequest request;  // agents and target_ids filled
  std::map<std::string, std::vector<Point>> truth;
};

absl::StatusOr<SceneFile> ParseSceneJson(const std::string& text);
absl::StatusOr<SceneFile> ReadSceneJson(const std::string& path);
std::string SceneToJson(const SceneFile& scene);

// A dataset sample as a request: agent "target" plus "n0", "n1", ... its neighbours.
SceneFile SceneFromSample(const Scene& scene, const std::vector<Point>& future, const std::string& target_id);

}  // namespace equidiff::client
