#include "request_limits.h"

#include "absl/strings/str_cat.h"

namespace equidiff::client {
namespace {

constexpr int kFullHistory = 15;      // points a target needs
constexpr int kDefaultSamples = 20;   // what the server uses for samples_per_target = 0
constexpr char kWho[] = " (checked by the client against GetModelInfo)";

int Targets(const v1::PredictRequest& r) {
  if (r.target_ids_size() > 0) return r.target_ids_size();
  int n = 0;
  for (const auto& a : r.agents()) n += a.history_size() >= kFullHistory;
  return n;
}

}  // namespace

absl::Status CheckAgainstLimits(const v1::PredictRequest& r, const v1::ModelInfo& info, bool stream) {
  if (info.max_agents() > 0 && r.agents_size() > info.max_agents())
    return absl::InvalidArgumentError(
        absl::StrCat("agents: ", r.agents_size(), " agents, at most ", info.max_agents(), " allowed", kWho));
  if (info.max_samples() > 0 && r.samples_per_target() > info.max_samples())
    return absl::InvalidArgumentError(absl::StrCat("samples_per_target: ", r.samples_per_target(), " is outside 0 .. ",
                                                   info.max_samples(), kWho));
  const int64_t rows = int64_t{Targets(r)} * (r.samples_per_target() > 0 ? r.samples_per_target() : kDefaultSamples);
  if (info.max_request_rows() > 0 && rows > info.max_request_rows())
    return absl::ResourceExhaustedError(
        absl::StrCat("request has ", rows, " sample rows, more than the server's max_request_rows=", info.max_request_rows(), kWho));
  if (stream && info.max_stream_rows() > 0 && rows > info.max_stream_rows())
    return absl::ResourceExhaustedError(absl::StrCat("PredictStream runs all of its ", rows,
                                                     " sample rows in one batch, and the server's max_stream_rows is ",
                                                     info.max_stream_rows(), kWho));
  const size_t bytes = r.ByteSizeLong();
  if (info.max_message_bytes() > 0 && bytes > static_cast<size_t>(info.max_message_bytes()))
    return absl::ResourceExhaustedError(absl::StrCat("request is ", bytes, " bytes, more than the server's max_message_bytes=",
                                                     info.max_message_bytes(), kWho));
  return absl::OkStatus();
}

}  // namespace equidiff::client
