// build_dataset: NGSIM-layout files (raw or CSV; real or simulated) -> train / val / test
// dataset files and a manifest. Each input file is one period: the vehicle-id split is per file.
// usage: build_dataset --out DIR [--skip_malformed] [--location us-101] [--split time|test|...] [--sample_stride 20] FILE...
#include <cstdio>
#include <filesystem>
#include <fstream>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/strings/str_cat.h"
#include "equidiff/data/dataset_io.h"
#include "equidiff/file_sha256.h"
#include "nlohmann/json.hpp"

ABSL_FLAG(std::string, out, "", "output directory");
ABSL_FLAG(bool, skip_malformed, false, "skip and count malformed rows instead of failing");
ABSL_FLAG(std::string, location, "", "CSV export only: keep rows of this Location");
ABSL_FLAG(std::string, name, "dataset", "file name prefix: NAME-train.safetensors, ...");
ABSL_FLAG(std::string, split, "vehicle_id",
          "vehicle_id: split each file by vehicle id (70/10/20 %, the literature's rule); time: split each "
          "file by time (train, 30 s gap, val, 30 s gap, test; see --val_start/--test_start); train, val "
          "or test: every sample goes there and only that file is written (simulated data: one seed per split)");
ABSL_FLAG(double, val_start, 0.55, "--split time: fraction of each file's period where validation begins");
ABSL_FLAG(double, test_start, 0.70, "--split time: fraction of each file's period where the test part begins");
ABSL_FLAG(double, gap_seconds, 30.0, "--split time: unused seconds before validation and before test");
ABSL_FLAG(int, sample_stride, 2,
          "10 Hz frames between one vehicle's samples (2 = 0.2 s; simulated data, where every vehicle "
          "is present, uses a longer stride to keep the files a manageable size)");

namespace {

std::string Sha256(const std::string& path) {
  auto h = equidiff::FileSha256(path);
  return h.ok() ? *h : "unreadable";
}

std::string SplitRuleText(const std::string& rule, const equidiff::data::BuildOptions& o) {
  if (rule == "vehicle_id") return "per source file: vehicle id <= 0.7 x max id -> train, <= 0.8 x -> val, else test";
  if (rule == "time")
    return absl::StrCat("per source file, by time: windows ending before ", o.time_val_start, " of the period minus ",
                        o.time_gap_frames / 10.0, " s -> train; from ", o.time_val_start, " to ", o.time_test_start,
                        " minus the gap -> val; starting after ", o.time_test_start, " -> test; the rest unused");
  return "every sample of every source file -> " + rule;
}

}  // namespace

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage("NGSIM-layout files -> EquiDiff dataset files. usage: build_dataset --out DIR FILE...");
  std::vector<char*> files = absl::ParseCommandLine(argc, argv);
  files.erase(files.begin());
  const std::string out = absl::GetFlag(FLAGS_out);
  if (out.empty() || files.empty()) {
    std::fprintf(stderr, "usage: build_dataset --out DIR [--skip_malformed] FILE...\n");
    return 2;
  }
  std::filesystem::create_directories(out);
  equidiff::ModelConfig cfg;  // history/future lengths, radius and neighbour count of docs/model.md#scene
  equidiff::data::BuildOptions opts;
  opts.sample_stride = absl::GetFlag(FLAGS_sample_stride);
  const std::string split_rule = absl::GetFlag(FLAGS_split);
  int fixed_split = -1;
  if (split_rule == "train") fixed_split = 0;
  else if (split_rule == "val") fixed_split = 1;
  else if (split_rule == "test") fixed_split = 2;
  else if (split_rule == "time") opts.split_rule = equidiff::data::SplitRule::kTime;
  else if (split_rule != "vehicle_id") {
    std::fprintf(stderr, "--split must be vehicle_id, time, train, val or test, got '%s'\n", split_rule.c_str());
    return 2;
  }
  opts.time_val_start = absl::GetFlag(FLAGS_val_start);
  opts.time_test_start = absl::GetFlag(FLAGS_test_start);
  opts.time_gap_frames = static_cast<int32_t>(absl::GetFlag(FLAGS_gap_seconds) * 10.0 + 0.5);
  if (!(opts.time_val_start > 0 && opts.time_val_start < opts.time_test_start && opts.time_test_start < 1) ||
      opts.time_gap_frames < 0) {
    std::fprintf(stderr, "--split time needs 0 < --val_start < --test_start < 1 and --gap_seconds >= 0\n");
    return 2;
  }
  if (opts.sample_stride < 1 || opts.sample_stride % opts.frame_step != 0) {
    std::fprintf(stderr, "--sample_stride must be a positive multiple of %d frames, got %d\n", opts.frame_step,
                 opts.sample_stride);
    return 2;
  }
  std::vector<equidiff::data::Sample> all;
  nlohmann::json sources = nlohmann::json::array();
  equidiff::data::BuildStats total;
  for (const char* file : files) {
    equidiff::data::ReaderOptions ro;
    ro.skip_malformed = absl::GetFlag(FLAGS_skip_malformed);
    ro.location = absl::GetFlag(FLAGS_location);
    ro.progress = [file](int64_t rows, int64_t bytes, int64_t size) {
      std::fprintf(stderr, "\r%s: %lld rows, %.0f%%", file, static_cast<long long>(rows), 100.0 * bytes / std::max<int64_t>(size, 1));
    };
    auto reader = equidiff::data::NgsimReader::Open(file, ro);
    if (!reader.ok()) {
      std::fprintf(stderr, "%s\n", std::string(reader.status().message()).c_str());
      return 1;
    }
    std::vector<equidiff::data::NgsimRow> rows;
    equidiff::data::NgsimRow row;
    while (true) {
      auto more = reader->Next(&row);
      if (!more.ok()) {
        std::fprintf(stderr, "\n%s\n", std::string(more.status().message()).c_str());
        return 1;
      }
      if (!*more) break;
      rows.push_back(row);
    }
    equidiff::data::BuildStats st;
    auto samples = equidiff::data::BuildSamples(rows, cfg, opts, &st);
    std::fprintf(stderr, "\r%s: %lld rows, %lld vehicles, %lld samples (%lld dropped for track gaps, %lld in "
                 "split gaps), %lld malformed rows skipped\n",
                 file, static_cast<long long>(st.rows), static_cast<long long>(st.vehicles),
                 static_cast<long long>(st.samples), static_cast<long long>(st.dropped_gap),
                 static_cast<long long>(st.dropped_time_gap),
                 static_cast<long long>(reader->skipped()));
    sources.push_back({{"file", std::filesystem::path(file).filename().string()}, {"sha256", Sha256(file)},
                       {"layout", reader->is_csv() ? "csv" : "raw"}, {"rows", st.rows},
                       {"malformed_rows_skipped", reader->skipped()}, {"vehicles", st.vehicles},
                       {"samples", st.samples}, {"dropped_gap", st.dropped_gap}, {"dropped_split_gap", st.dropped_time_gap},
                       {"train", fixed_split < 0 ? st.per_split[0] : (fixed_split == 0 ? st.samples : 0)},
                       {"val", fixed_split < 0 ? st.per_split[1] : (fixed_split == 1 ? st.samples : 0)},
                       {"test", fixed_split < 0 ? st.per_split[2] : (fixed_split == 2 ? st.samples : 0)}});
    for (auto& s : samples) {
      if (fixed_split >= 0) s.split = static_cast<equidiff::data::Split>(fixed_split);
      all.push_back(std::move(s));
    }
  }
  nlohmann::json manifest = {
      {"sources", sources},
      {"split_rule", SplitRuleText(split_rule, opts)},
      {"settings", {{"frame_step", opts.frame_step}, {"sample_stride_frames", opts.sample_stride},
                    {"history_points", cfg.history_len}, {"future_points", cfg.future_len},
                    {"neighbour_radius_m", cfg.neighbour_radius}, {"max_neighbours", cfg.max_neighbours},
                    {"units", "metres (feet x 0.3048); x = Local_X (lateral), y = Local_Y (longitudinal)"}}},
      {"files", nlohmann::json::object()}};
  const char* names[3] = {"train", "val", "test"};
  for (int split = 0; split < 3; ++split) {
    if (fixed_split >= 0 && split != fixed_split) continue;
    std::vector<const equidiff::data::Sample*> part;
    int64_t nbrs = 0;
    for (const auto& s : all)
      if (static_cast<int>(s.split) == split) {
        part.push_back(&s);
        nbrs += s.scene.neighbours.size();
      }
    const std::string path = absl::StrCat(out, "/", absl::GetFlag(FLAGS_name), "-", names[split], ".safetensors");
    auto st = equidiff::data::WriteDataset(path, part, cfg, {{"split", names[split]}, {"sources", sources.dump()}});
    if (!st.ok()) {
      std::fprintf(stderr, "%s\n", std::string(st.message()).c_str());
      return 1;
    }
    manifest["files"][names[split]] = {{"file", std::filesystem::path(path).filename().string()},
                                       {"samples", part.size()}, {"neighbours", nbrs}};
    std::fprintf(stderr, "%s: %zu samples, %.2f neighbours per sample\n", path.c_str(), part.size(),
                 part.empty() ? 0.0 : double(nbrs) / part.size());
  }
  const std::string manifest_name = fixed_split >= 0 ? absl::StrCat(absl::GetFlag(FLAGS_name), "-", split_rule)
                                                     : absl::GetFlag(FLAGS_name);
  std::ofstream(absl::StrCat(out, "/", manifest_name, "-manifest.json")) << manifest.dump(2) << "\n";
  return 0;
}
