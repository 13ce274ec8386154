// Load generator: closed loop (a fixed number of requests in flight) or open loop (a fixed
// arrival rate), for a duration after a warm-up, over scenes drawn in turn from a list.
// Reports counts per status, requests/s, samples/s, latency percentiles and a histogram, and
// the server's own queue vs compute split (from the replies' timings).
#pragma once

#include <map>
#include <string>
#include <vector>

#include "equidiff/v1/equidiff.grpc.pb.h"
#include "nlohmann/json.hpp"

namespace equidiff::client {

struct LoadOptions {
  std::string target;          // gRPC target ("host:port" or "ipv4:a:p,b:q" for round robin)
  int concurrency = 8;         // closed loop: requests in flight
  double rate = 0;             // open loop: requests per second (> 0 selects open loop)
  double duration_s = 10, warmup_s = 2;
  double deadline_s = 30;      // per request
  std::vector<v1::PredictRequest> requests;  // used in turn
  bool progress = true;
};

struct LoadReport {
  int64_t sent = 0, completed = 0, ok = 0;
  std::map<std::string, int64_t> by_status;
  std::vector<double> latency_ms;  // successful requests, measured window only
  double window_s = 0;
  int64_t samples = 0;
  double server_queue_ms = 0, server_context_ms = 0, server_diffusion_ms = 0;  // means over OK replies
  nlohmann::json ToJson() const;
  std::string ToText() const;
};

LoadReport RunLoad(const LoadOptions& options);

}  // namespace equidiff::client
