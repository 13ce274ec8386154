// The HTTP/JSON API (docs/http-api.md): POST /v1/predict, POST /v1/predict:stream (server-sent
// events), GET /v1/model and GET /healthz. Bodies are the proto's canonical JSON mapping, made
// and read by protobuf itself (JsonStringToMessage / MessageToJsonString); everything else goes
// through the same Predictor as gRPC, so the answer and the status message are gRPC's. These
// handlers see plain structs (no HTTP library here); ops/ binds them to transport/http_listener.
#pragma once

#include <functional>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "api/predictor.h"
#include "equidiff/v1/equidiff.pb.h"

namespace equidiff::server {

struct HttpCall {
  std::string body;
  std::string peer;
  std::function<std::string(const std::string& name)> header;  // empty when absent
  std::function<bool()> client_gone;
};

struct HttpReply {
  int status = 200;
  std::string content_type = "application/json";
  std::string body;
  std::vector<std::pair<std::string, std::string>> headers;
  // Set for a stream: writes the events through `write` (false once the client is gone).
  std::function<void(const std::function<bool(std::string_view)>& write)> stream;
};

class HttpJsonService {
 public:
  // The deadline of a call, as a whole number of milliseconds from when it arrives.
  static constexpr char kTimeoutHeader[] = "X-Request-Timeout-Ms";
  // A stream whose client falls this far behind skips snapshots (as gRPC's).
  static constexpr int64_t kMaxPendingSnapshotBytes = 4 << 20;

  HttpJsonService(Predictor* predictor, std::function<v1::ModelInfo()> model_info, std::function<bool()> healthy);

  HttpReply Predict(const HttpCall& call);
  HttpReply PredictStream(const HttpCall& call);
  HttpReply ModelInfo(const HttpCall& call);
  HttpReply Health(const HttpCall& call) const;

  // 400, 429, 504, 503, 499 or 500 by the gRPC code (docs/http-api.md).
  static int HttpStatus(absl::StatusCode code);
  // {"code": "INVALID_ARGUMENT", "message": "..."} with the status's HTTP code.
  static HttpReply ErrorReply(const absl::Status& status);

 private:
  const Predictor& predictor() const { return *predictor_; }
  Predictor* predictor_;
  std::function<v1::ModelInfo()> model_info_;
  std::function<bool()> healthy_;
};

}  // namespace equidiff::server
