// Dataset files: one safetensors file per split, read by the Python trainer
// (training/equidiff/dataset.py) and the C++ evaluator. All tensors are float32 (integers
// below 2^24 are exact in float32: ids, frames, counts):
//   target    (S, 15, 2)  history, NGSIM local frame, metres, oldest first
//   future    (S, 25, 2)
//   vehicle   (S), frame (S)
//   nbr_start (S + 1)     neighbours of sample i are rows nbr_start[i] .. nbr_start[i+1]-1
//   nbr_pos   (M, 15, 2)  aligned at the end (row 14 = now), zero before the first point
//   nbr_len   (M)         number of points, 2 .. 15
// __metadata__ holds "format": "equidiff-dataset", "format_version": "1" and the build settings.
#pragma once

#include <map>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "equidiff/data/sample_builder.h"

namespace equidiff::data {

absl::Status WriteDataset(const std::string& path, const std::vector<const Sample*>& samples,
                          const ModelConfig& config, std::map<std::string, std::string> metadata);

struct Dataset {
  std::vector<Sample> samples;
  std::map<std::string, std::string> metadata;
};
absl::StatusOr<Dataset> ReadDataset(const std::string& path, const ModelConfig& config);

}  // namespace equidiff::data
