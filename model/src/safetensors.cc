#include "equidiff/safetensors.h"

#include <algorithm>
#include <bit>
#include <cstring>
#include <fstream>
#include <limits>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "nlohmann/json.hpp"

namespace equidiff {
namespace {

static_assert(std::endian::native == std::endian::little,
              "the loader copies little-endian float32 data directly");

constexpr uint64_t kMaxHeaderBytes = 100u << 20;  // the format's own limit

absl::Status Bad(const std::string& source, const std::string& what) {
  return absl::InvalidArgumentError(absl::StrCat(source, ": ", what));
}

struct Span {
  std::string name;
  uint64_t begin, end;
};

}  // namespace

std::string ShapeString(const std::vector<int64_t>& shape) {
  return absl::StrCat("[", absl::StrJoin(shape, ","), "]");
}

absl::StatusOr<SafetensorsFile> ParseSafetensors(const std::string& bytes, const std::string& source) {
  using nlohmann::json;
  if (bytes.size() < 8)
    return Bad(source, absl::StrCat("file is ", bytes.size(), " bytes, too short for the 8-byte header length"));
  uint64_t header_len = 0;
  std::memcpy(&header_len, bytes.data(), 8);
  if (header_len > kMaxHeaderBytes)
    return Bad(source, absl::StrCat("header length ", header_len, " exceeds the 100 MiB limit"));
  if (8 + header_len > bytes.size())
    return Bad(source, absl::StrCat("header length ", header_len, " runs past the end of the file (",
                                    bytes.size(), " bytes)"));
  json header = json::parse(bytes.begin() + 8, bytes.begin() + 8 + header_len, nullptr, false);
  if (header.is_discarded())
    return Bad(source, "header (bytes 8.." + std::to_string(8 + header_len) + ") is not valid JSON");
  if (!header.is_object()) return Bad(source, "header is not a JSON object");

  const uint64_t data_begin = 8 + header_len;
  const uint64_t data_size = bytes.size() - data_begin;
  SafetensorsFile out;
  std::vector<Span> spans;
  for (auto it = header.begin(); it != header.end(); ++it) {
    const std::string& name = it.key();
    const json& info = it.value();
    if (name == "__metadata__") {
      if (!info.is_object()) return Bad(source, "__metadata__ is not an object");
      for (auto m = info.begin(); m != info.end(); ++m) {
        if (!m.value().is_string())
          return Bad(source, absl::StrCat("__metadata__ entry '", m.key(), "' is not a string"));
        out.metadata[m.key()] = m.value().get<std::string>();
      }
      continue;
    }
    const std::string t = "tensor '" + name + "'";
    if (!info.is_object()) return Bad(source, t + ": entry is not an object");
    auto dtype = info.find("dtype");
    auto shape = info.find("shape");
    auto offsets = info.find("data_offsets");
    if (dtype == info.end() || !dtype->is_string()) return Bad(source, t + ": missing string 'dtype'");
    if (*dtype != "F32")
      return Bad(source, absl::StrCat(t, ": dtype ", dtype->get<std::string>(), ", expected F32"));
    if (shape == info.end() || !shape->is_array()) return Bad(source, t + ": missing array 'shape'");
    if (offsets == info.end() || !offsets->is_array() || offsets->size() != 2 ||
        !(*offsets)[0].is_number_unsigned() || !(*offsets)[1].is_number_unsigned())
      return Bad(source, t + ": 'data_offsets' must be two non-negative integers");
    TensorData td;
    uint64_t numel = 1;
    for (const json& d : *shape) {
      if (!d.is_number_unsigned()) return Bad(source, t + ": shape entries must be non-negative integers");
      uint64_t v = d.get<uint64_t>();
      if (v != 0 && numel > std::numeric_limits<uint32_t>::max() / v)
        return Bad(source, t + ": shape is too large");
      numel *= v;
      td.shape.push_back(static_cast<int64_t>(v));
    }
    uint64_t begin = (*offsets)[0].get<uint64_t>(), end = (*offsets)[1].get<uint64_t>();
    if (end < begin)
      return Bad(source, absl::StrCat(t, ": data_offsets [", begin, ",", end, "] end before they begin"));
    if (end - begin != numel * 4)
      return Bad(source, absl::StrCat(t, ": shape ", ShapeString(td.shape), " needs ", numel * 4,
                                      " bytes but data_offsets [", begin, ",", end, "] hold ", end - begin));
    if (end > data_size)
      return Bad(source, absl::StrCat(t, ": data_offsets [", begin, ",", end, "] run past the end of the ",
                                      data_size, "-byte data region (file truncated?)"));
    td.values.resize(numel);
    if (numel) std::memcpy(td.values.data(), bytes.data() + data_begin + begin, numel * 4);
    spans.push_back({name, begin, end});
    out.tensors.emplace(name, std::move(td));
  }
  std::sort(spans.begin(), spans.end(), [](const Span& a, const Span& b) { return a.begin < b.begin; });
  for (size_t i = 1; i < spans.size(); ++i)
    if (spans[i].begin < spans[i - 1].end)
      return Bad(source, absl::StrCat("tensors '", spans[i - 1].name, "' and '", spans[i].name,
                                      "' overlap at data byte offset ", spans[i].begin));
  return out;
}

absl::StatusOr<SafetensorsFile> ReadSafetensors(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat(path, ": cannot open weights file"));
  std::ostringstream buf;
  buf << in.rdbuf();
  if (in.bad()) return absl::DataLossError(absl::StrCat(path, ": read error"));
  return ParseSafetensors(buf.str(), path);
}

}  // namespace equidiff

namespace equidiff {

absl::Status WriteSafetensors(const std::string& path, const std::map<std::string, TensorData>& tensors,
                              const std::map<std::string, std::string>& metadata) {
  nlohmann::json header = nlohmann::json::object();
  header["__metadata__"] = metadata;
  uint64_t offset = 0;
  for (const auto& [name, t] : tensors) {
    header[name] = {{"dtype", "F32"}, {"shape", t.shape}, {"data_offsets", {offset, offset + t.values.size() * 4}}};
    offset += t.values.size() * 4;
  }
  std::string text = header.dump();
  text.append((8 - text.size() % 8) % 8, ' ');
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) return absl::PermissionDeniedError(absl::StrCat(path, ": cannot open for writing"));
  const uint64_t n = text.size();
  out.write(reinterpret_cast<const char*>(&n), 8);
  out.write(text.data(), static_cast<std::streamsize>(text.size()));
  for (const auto& [_, t] : tensors)
    out.write(reinterpret_cast<const char*>(t.values.data()), static_cast<std::streamsize>(t.values.size() * 4));
  out.close();
  if (!out) return absl::DataLossError(absl::StrCat(path, ": write failed"));
  return absl::OkStatus();
}

}  // namespace equidiff
