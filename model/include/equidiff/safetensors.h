// Reads a safetensors file (8-byte little-endian header length, JSON header, raw data) and
// validates it completely before anything uses it: header bounds, JSON, dtype, shape vs byte
// count, offsets inside the data region, no overlaps. Every failure names the tensor or the
// byte offset. Only float32 tensors are accepted (docs/model.md#weights-file).
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace equidiff {

struct TensorData {
  std::vector<int64_t> shape;
  std::vector<float> values;  // row-major
  int64_t numel() const { return static_cast<int64_t>(values.size()); }
};

struct SafetensorsFile {
  std::map<std::string, TensorData> tensors;
  std::map<std::string, std::string> metadata;
};

absl::StatusOr<SafetensorsFile> ReadSafetensors(const std::string& path);
// The same checks on bytes already in memory (`source` names them in messages).
absl::StatusOr<SafetensorsFile> ParseSafetensors(const std::string& bytes, const std::string& source);

std::string ShapeString(const std::vector<int64_t>& shape);

}  // namespace equidiff

namespace equidiff {
// Writes tensors (sorted by name, 8-byte aligned header) and string metadata.
absl::Status WriteSafetensors(const std::string& path, const std::map<std::string, TensorData>& tensors,
                              const std::map<std::string, std::string>& metadata);
}  // namespace equidiff
