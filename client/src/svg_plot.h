// SVG figures of a prediction: the neighbours' and the target's histories, the samples, their
// mean, the 95 % ellipses at 1..5 s and, when known, the ground truth. The view is centred on
// the target and turned so that it drives to the right.
#pragma once

#include <string>
#include <vector>

#include "equidiff/v1/equidiff.pb.h"
#include "scene_json.h"

namespace equidiff::client {

struct Panel {
  std::string title;
  const v1::TargetPrediction* prediction = nullptr;  // statistics + samples (may be null)
  std::vector<std::vector<Point>> samples;           // used when prediction has no samples
};

// One row of panels (a single prediction, or the snapshots of a stream) for target `id`.
std::string RenderSvg(const SceneFile& scene, const std::string& id, const std::vector<Panel>& panels);

}  // namespace equidiff::client
