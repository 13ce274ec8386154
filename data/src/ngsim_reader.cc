#include "equidiff/data/ngsim_reader.h"

#include <charconv>
#include <cmath>

#include "absl/strings/ascii.h"
#include "absl/strings/string_view.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"

namespace equidiff::data {
namespace {

constexpr double kFeet = 0.3048;
constexpr int kRawColumns = 18;
constexpr size_t kCsvColumns = 25;

template <typename T>
bool ParseNumber(absl::string_view s, T* out) {
  s = absl::StripAsciiWhitespace(s);
  if (s.empty()) return false;
  if constexpr (std::is_floating_point_v<T>) {
    // from_chars for double is available in GCC 12.
    auto r = std::from_chars(s.data(), s.data() + s.size(), *out);
    return r.ec == std::errc() && r.ptr == s.data() + s.size() && std::isfinite(*out);
  } else {
    double d;
    auto r = std::from_chars(s.data(), s.data() + s.size(), d);
    if (r.ec != std::errc() || r.ptr != s.data() + s.size() || d != std::floor(d) || std::abs(d) > 2e9) return false;
    *out = static_cast<T>(d);
    return true;
  }
}

const char* kRawNames[kRawColumns] = {"Vehicle_ID", "Frame_ID", "Total_Frames", "Global_Time", "Local_X",
                                      "Local_Y", "Global_X", "Global_Y", "v_Length", "v_Width", "v_Class",
                                      "v_Vel", "v_Acc", "Lane_ID", "Preceding", "Following",
                                      "Space_Headway", "Time_Headway"};

}  // namespace

absl::Status NgsimReader::Error(int column, const std::string& what) const {
  return absl::InvalidArgumentError(absl::StrCat(path_, ":", line_no_, ": column ", column, ": ", what));
}

absl::StatusOr<NgsimReader> NgsimReader::Open(const std::string& path, ReaderOptions options) {
  NgsimReader r;
  r.path_ = path;
  r.options_ = std::move(options);
  r.in_.open(path, std::ios::binary);
  if (!r.in_) return absl::NotFoundError(absl::StrCat(path, ": cannot open"));
  r.in_.seekg(0, std::ios::end);
  r.size_ = r.in_.tellg();
  r.in_.seekg(0);
  std::string first;
  while (std::getline(r.in_, first)) {
    ++r.line_no_;
    if (!absl::StripAsciiWhitespace(first).empty()) break;
  }
  if (first.find(',') != std::string::npos && first.find("Vehicle_ID") != std::string::npos) {
    r.csv_ = true;
    std::vector<std::string> names = absl::StrSplit(absl::StripAsciiWhitespace(first), ',');
    r.csv_columns_ = names.size();
    for (size_t i = 0; i < names.size(); ++i) {
      std::string n(absl::StripAsciiWhitespace(names[i]));
      if (n == "Vehicle_ID") r.col_vehicle_ = i;
      else if (n == "Frame_ID") r.col_frame_ = i;
      else if (n == "Local_X") r.col_x_ = i;
      else if (n == "Local_Y") r.col_y_ = i;
      else if (n == "Lane_ID") r.col_lane_ = i;
      else if (n == "Location") r.col_location_ = i;
    }
    if (r.csv_columns_ != kCsvColumns)
      return r.Error(0, absl::StrCat("CSV header has ", r.csv_columns_, " columns, expected ", kCsvColumns));
    for (auto [col, name] : {std::pair<int, const char*>{r.col_vehicle_, "Vehicle_ID"}, {r.col_frame_, "Frame_ID"},
                             {r.col_x_, "Local_X"}, {r.col_y_, "Local_Y"}, {r.col_lane_, "Lane_ID"},
                             {r.col_location_, "Location"}})
      if (col < 0) return r.Error(0, absl::StrCat("CSV header lacks column '", name, "'"));
  } else {
    r.pending_ = first;
    r.has_pending_ = !absl::StripAsciiWhitespace(first).empty();
  }
  return r;
}

absl::Status NgsimReader::ParseRaw(const std::string& line, NgsimRow* row) const {
  std::vector<absl::string_view> f = absl::StrSplit(line, absl::ByAnyChar(" \t\r"), absl::SkipEmpty());
  if (static_cast<int>(f.size()) != kRawColumns)
    return Error(static_cast<int>(std::min<size_t>(f.size(), kRawColumns)) + 1,
                 absl::StrCat("expected ", kRawColumns, " whitespace-separated columns, found ", f.size()));
  double x, y;
  if (!ParseNumber(f[0], &row->vehicle)) return Error(1, absl::StrCat(kRawNames[0], " is not an integer: '", f[0], "'"));
  if (!ParseNumber(f[1], &row->frame)) return Error(2, absl::StrCat(kRawNames[1], " is not an integer: '", f[1], "'"));
  if (!ParseNumber(f[4], &x)) return Error(5, absl::StrCat(kRawNames[4], " is not a number: '", f[4], "'"));
  if (!ParseNumber(f[5], &y)) return Error(6, absl::StrCat(kRawNames[5], " is not a number: '", f[5], "'"));
  if (!ParseNumber(f[13], &row->lane)) return Error(14, absl::StrCat(kRawNames[13], " is not an integer: '", f[13], "'"));
  for (int c : {2, 3, 6, 7, 8, 9, 10, 11, 12, 14, 15, 16, 17}) {
    double v;
    if (!ParseNumber(f[c], &v)) return Error(c + 1, absl::StrCat(kRawNames[c], " is not a number: '", f[c], "'"));
  }
  row->x = x * kFeet;
  row->y = y * kFeet;
  return absl::OkStatus();
}

absl::Status NgsimReader::ParseCsv(const std::string& line, NgsimRow* row, bool* keep) const {
  std::vector<absl::string_view> f = absl::StrSplit(absl::StripTrailingAsciiWhitespace(line), ',');
  if (f.size() != csv_columns_)
    return Error(static_cast<int>(std::min(f.size(), csv_columns_)) + 1,
                 absl::StrCat("expected ", csv_columns_, " comma-separated columns, found ", f.size()));
  double x, y;
  if (!ParseNumber(f[col_vehicle_], &row->vehicle)) return Error(col_vehicle_ + 1, "Vehicle_ID is not an integer");
  if (!ParseNumber(f[col_frame_], &row->frame)) return Error(col_frame_ + 1, "Frame_ID is not an integer");
  if (!ParseNumber(f[col_x_], &x)) return Error(col_x_ + 1, "Local_X is not a number");
  if (!ParseNumber(f[col_y_], &y)) return Error(col_y_ + 1, "Local_Y is not a number");
  if (!ParseNumber(f[col_lane_], &row->lane)) return Error(col_lane_ + 1, "Lane_ID is not an integer");
  row->x = x * kFeet;
  row->y = y * kFeet;
  *keep = options_.location.empty() || absl::StripAsciiWhitespace(f[col_location_]) == options_.location;
  return absl::OkStatus();
}

absl::StatusOr<bool> NgsimReader::Next(NgsimRow* row) {
  std::string line;
  while (true) {
    if (has_pending_) {
      line = std::move(pending_);
      has_pending_ = false;
    } else {
      if (!std::getline(in_, line)) {
        if (in_.bad()) return absl::DataLossError(absl::StrCat(path_, ": read error at line ", line_no_));
        return false;
      }
      ++line_no_;
    }
    if (absl::StripAsciiWhitespace(line).empty()) continue;
    bool keep = true;
    absl::Status s = csv_ ? ParseCsv(line, row, &keep) : ParseRaw(line, row);
    if (!s.ok()) {
      if (!options_.skip_malformed) return s;
      ++skipped_;
      continue;
    }
    if (!keep) continue;
    ++rows_;
    if (options_.progress && rows_ % options_.progress_every == 0)
      options_.progress(rows_, static_cast<int64_t>(in_.tellg()), size_);
    return true;
  }
}

absl::StatusOr<std::vector<NgsimRow>> ReadNgsimFile(const std::string& path, ReaderOptions options) {
  auto reader = NgsimReader::Open(path, std::move(options));
  if (!reader.ok()) return reader.status();
  std::vector<NgsimRow> rows;
  NgsimRow row;
  while (true) {
    auto more = reader->Next(&row);
    if (!more.ok()) return more.status();
    if (!*more) break;
    rows.push_back(row);
  }
  return rows;
}

}  // namespace equidiff::data
