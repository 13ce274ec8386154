// Streaming reader for NGSIM trajectory files in either layout:
//  - the official raw text files: 18 whitespace-separated columns, feet, 10 Hz;
//  - the data.transportation.gov CSV export: a header row and 25 comma-separated columns,
//    among them Vehicle_ID, Frame_ID, Local_X, Local_Y, Lane_ID and Location.
// It reads a line at a time (memory does not grow with the file) and keeps only what the
// scene builder needs. A malformed row is an error naming file, line and column, unless
// skip_malformed is set, in which case it is counted and skipped.
#pragma once

#include <cstdint>
#include <fstream>
#include <functional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace equidiff::data {

struct NgsimRow {
  int32_t vehicle = 0;
  int32_t frame = 0;     // 0.1 s units
  double x = 0, y = 0;   // metres: Local_X (lateral), Local_Y (longitudinal)
  int32_t lane = 0;
};

struct ReaderOptions {
  bool skip_malformed = false;
  // Called every `progress_every` rows with (rows, bytes read, file size).
  std::function<void(int64_t, int64_t, int64_t)> progress;
  int64_t progress_every = 500000;
  std::string location;  // CSV only: keep rows of this Location (empty = all)
};

class NgsimReader {
 public:
  static absl::StatusOr<NgsimReader> Open(const std::string& path, ReaderOptions options = {});
  // Reads the next row; returns false at the end of the file.
  absl::StatusOr<bool> Next(NgsimRow* row);
  int64_t rows() const { return rows_; }
  int64_t skipped() const { return skipped_; }
  int64_t line() const { return line_no_; }
  bool is_csv() const { return csv_; }

 private:
  absl::Status ParseRaw(const std::string& line, NgsimRow* row) const;
  absl::Status ParseCsv(const std::string& line, NgsimRow* row, bool* keep) const;
  absl::Status Error(int column, const std::string& what) const;

  std::string path_;
  ReaderOptions options_;
  std::ifstream in_;
  bool csv_ = false;
  int64_t size_ = 0, rows_ = 0, skipped_ = 0, line_no_ = 0;
  // CSV column indices.
  int col_vehicle_ = -1, col_frame_ = -1, col_x_ = -1, col_y_ = -1, col_lane_ = -1, col_location_ = -1;
  size_t csv_columns_ = 0;
  std::string pending_;  // first data line read while detecting the layout
  bool has_pending_ = false;
};

// Reads a whole file (convenience for tools and tests).
absl::StatusOr<std::vector<NgsimRow>> ReadNgsimFile(const std::string& path, ReaderOptions options = {});

}  // namespace equidiff::data
