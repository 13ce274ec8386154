// Load generator: closed loop (a fixed number of requests in flight) or open loop (a fixed
// arrival rate), for a duration after a warm-up, over scenes drawn in turn from a list.
// Reports counts per status, requests/s, samples/s, latency percentiles and a histogram,
// completions per status code over time, and the server's own queue vs compute split (from the
// replies' timings). ToJson() is the one place these numbers are computed: the text summary,
// the --json_out file and the HTML page (html_report.h) all read them from it.
#pragma once

#include <map>
#include <memory>
#include <string>
#include <vector>

#include "equidiff/v1/equidiff.grpc.pb.h"
#include "grpcpp/grpcpp.h"
#include "nlohmann/json.hpp"

namespace equidiff::client {

struct LoadOptions {
  std::shared_ptr<grpc::Channel> channel;  // see channel.h
  std::string address;                     // for the report only
  int concurrency = 8;                     // closed loop: requests in flight
  double rate = 0;                         // open loop: requests per second (> 0 selects open loop)
  double duration_s = 10, warmup_s = 2;
  double deadline_s = 30;                     // per request
  std::vector<v1::PredictRequest> requests;  // used in turn
  bool progress = true;
};

// What the report says about how the run was made.
struct LoadSettings {
  std::string address, mode, sampler;
  int concurrency = 0, scenes = 0, samples_per_target = 0, ddim_steps = 0;
  double rate = 0, duration_s = 0, warmup_s = 0, deadline_s = 0;
};

// One measured call: when it finished (seconds after the measured window opened) and how.
struct Completion {
  double t_s = 0;
  int code = 0;  // grpc::StatusCode
};

// Why a failed call failed, from its status: what an overload soak must tell apart.
enum class FailureKind {
  kRefused,     // answered at admission, before queueing (RESOURCE_EXHAUSTED, or the server's
                // "cannot finish before the deadline" estimate): should take milliseconds
  kNotStarted,  // queued, then refused before any compute ("not started", "deadline passed while queued")
  kExpired,     // admitted, and the deadline passed during its diffusion or in transit
  kOther,
};
FailureKind ClassifyFailure(const grpc::Status& status);
const char* FailureKindName(FailureKind kind);  // "refused", "not_started", "expired", "other"

struct LoadReport {
  LoadSettings settings;
  int64_t sent = 0, completed = 0, ok = 0;
  std::map<std::string, int64_t> by_status;
  std::vector<double> latency_ms;  // successful requests, measured window only
  std::vector<double> error_latency_ms;  // failed ones (rejections at admission, expiries)
  std::map<FailureKind, std::vector<double>> failure_latency_ms;  // the same, by kind
  std::vector<Completion> completions;  // every measured call, in completion order
  double window_s = 0;
  int64_t samples = 0;
  double server_queue_ms = 0, server_context_ms = 0, server_diffusion_ms = 0;  // means over OK replies
  // The most calls the client held at once: in flight, or finished and not yet destroyed (the
  // client's own memory; finished calls are destroyed every 200 ms).
  int64_t peak_calls_held = 0;
  nlohmann::json ToJson() const;
  std::string ToText() const;
};

LoadReport RunLoad(const LoadOptions& options);

// Settings of a run with these options (filled into every report RunLoad returns).
LoadSettings SettingsOf(const LoadOptions& options);

}  // namespace equidiff::client
