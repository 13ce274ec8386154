#include "equidiff/data/dataset_io.h"

#include "absl/strings/str_cat.h"
#include "equidiff/safetensors.h"

namespace equidiff::data {

absl::Status WriteDataset(const std::string& path, const std::vector<const Sample*>& samples,
                          const ModelConfig& cfg, std::map<std::string, std::string> metadata) {
  const int64_t s = static_cast<int64_t>(samples.size()), h = cfg.history_len, f = cfg.future_len;
  std::map<std::string, TensorData> t;
  auto& target = t["target"];
  auto& future = t["future"];
  auto& vehicle = t["vehicle"];
  auto& frame = t["frame"];
  auto& start = t["nbr_start"];
  auto& pos = t["nbr_pos"];
  auto& len = t["nbr_len"];
  target.shape = {s, h, 2};
  future.shape = {s, f, 2};
  vehicle.shape = frame.shape = {s};
  start.shape = {s + 1};
  start.values.push_back(0);
  int64_t m = 0;
  for (const Sample* x : samples) {
    for (Point p : x->scene.target) target.values.insert(target.values.end(), {float(p.x), float(p.y)});
    for (Point p : x->future) future.values.insert(future.values.end(), {float(p.x), float(p.y)});
    vehicle.values.push_back(float(x->vehicle));
    frame.values.push_back(float(x->frame));
    for (const auto& n : x->scene.neighbours) {
      const size_t pad = h - n.size();
      pos.values.insert(pos.values.end(), 2 * pad, 0.0f);
      for (Point p : n) pos.values.insert(pos.values.end(), {float(p.x), float(p.y)});
      len.values.push_back(float(n.size()));
      ++m;
    }
    start.values.push_back(float(m));
  }
  pos.shape = {m, h, 2};
  len.shape = {m};
  metadata["format"] = "equidiff-dataset";
  metadata["format_version"] = "1";
  return WriteSafetensors(path, t, metadata);
}

absl::StatusOr<Dataset> ReadDataset(const std::string& path, const ModelConfig& cfg) {
  auto file = ReadSafetensors(path);
  if (!file.ok()) return file.status();
  if (file->metadata["format"] != "equidiff-dataset")
    return absl::InvalidArgumentError(absl::StrCat(path, ": not an equidiff dataset file"));
  auto get = [&](const char* name) -> const TensorData* {
    auto it = file->tensors.find(name);
    return it == file->tensors.end() ? nullptr : &it->second;
  };
  const TensorData *target = get("target"), *future = get("future"), *vehicle = get("vehicle"),
                   *frame = get("frame"), *start = get("nbr_start"), *pos = get("nbr_pos"), *len = get("nbr_len");
  for (auto [p, n] : {std::pair{target, "target"}, {future, "future"}, {vehicle, "vehicle"}, {frame, "frame"},
                      {start, "nbr_start"}, {pos, "nbr_pos"}, {len, "nbr_len"}})
    if (!p) return absl::InvalidArgumentError(absl::StrCat(path, ": missing tensor '", n, "'"));
  const int64_t s = vehicle->numel(), h = cfg.history_len, f = cfg.future_len;
  if (target->shape != std::vector<int64_t>{s, h, 2} || future->shape != std::vector<int64_t>{s, f, 2} ||
      start->numel() != s + 1 || pos->shape.size() != 3 || len->numel() != pos->shape[0])
    return absl::InvalidArgumentError(absl::StrCat(path, ": tensor shapes do not fit together"));
  Dataset d;
  d.metadata = file->metadata;
  d.samples.resize(s);
  for (int64_t i = 0; i < s; ++i) {
    Sample& x = d.samples[i];
    x.vehicle = static_cast<int32_t>(vehicle->values[i]);
    x.frame = static_cast<int32_t>(frame->values[i]);
    for (int64_t k = 0; k < h; ++k) x.scene.target.push_back({target->values[(i * h + k) * 2], target->values[(i * h + k) * 2 + 1]});
    for (int64_t k = 0; k < f; ++k) x.future.push_back({future->values[(i * f + k) * 2], future->values[(i * f + k) * 2 + 1]});
    const int64_t a = static_cast<int64_t>(start->values[i]), b = static_cast<int64_t>(start->values[i + 1]);
    if (a < 0 || b < a || b > len->numel())
      return absl::InvalidArgumentError(absl::StrCat(path, ": nbr_start[", i, "] out of range"));
    for (int64_t j = a; j < b; ++j) {
      const int64_t n = static_cast<int64_t>(len->values[j]);
      if (n < 2 || n > h) return absl::InvalidArgumentError(absl::StrCat(path, ": nbr_len[", j, "] = ", n));
      std::vector<Point> tr;
      for (int64_t k = h - n; k < h; ++k) tr.push_back({pos->values[(j * h + k) * 2], pos->values[(j * h + k) * 2 + 1]});
      x.scene.neighbours.push_back(std::move(tr));
    }
  }
  return d;
}

}  // namespace equidiff::data
