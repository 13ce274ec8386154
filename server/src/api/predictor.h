// The one front door to the model for every transport: the gRPC handlers (service.cc) and the
// HTTP/JSON ones (http_json_service.cc) only decode and encode, and call this with the proto
// request, a deadline and callbacks. Validation, the deadline on the scheduler's clock,
// admission, replies built from the results, the requests_total metric and the request log
// are here, so both transports give the same answer and the same status for the same request.
#pragma once

#include <atomic>
#include <chrono>
#include <functional>
#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "api/request_log.h"
#include "api/trace_context.h"
#include "equidiff/engine.h"
#include "equidiff/v1/equidiff.pb.h"
#include "ops/metrics.h"
#include "scheduling/model_slot.h"
#include "scheduling/prepared_request.h"
#include "scheduling/scheduler.h"

namespace equidiff::server {

class Predictor {
 public:
  // Each call is parsed with, and pinned to, the weights `model` holds when it is prepared.
  Predictor(const ModelSlot* model, Scheduler* scheduler, Metrics* metrics, Limits limits);

  // While false every call gets UNAVAILABLE (not ready / draining).
  void SetServing(bool serving) { serving_ = serving; }
  bool serving() const { return serving_; }
  // Where finished calls are logged (nullptr: nowhere); set before serving.
  void SetRequestLog(RequestLog* log) { log_ = log; }
  std::string model_version() const { return model_->Get()->model_version; }  // serving now
  Metrics& metrics() const { return *metrics_; }

  // UNAVAILABLE when not serving, INVALID_ARGUMENT naming the field; else the work, pinned to
  // the weights serving now (Work::engine), with `deadline` (system clock; time_point::max()
  // for none) converted to the scheduler's clock.
  absl::StatusOr<std::shared_ptr<Work>> Prepare(const v1::PredictRequest& request,
                                                std::chrono::system_clock::time_point deadline) const;

  struct Callbacks {
    // Streams only (leave both empty for a unary call): asked before each snapshot is built
    // (false skips it: the client is behind), then given it. On a compute thread.
    std::function<bool()> wants_snapshot;
    std::function<void(v1::PredictStreamResponse&& snapshot)> on_snapshot;
    // Exactly once, on a compute thread, unless Submit refused the work: the status and, when
    // it is OK, the reply (INTERNAL instead if any number is not finite).
    std::function<void(const absl::Status& status, v1::PredictResponse* reply)> on_done;
  };
  // Admission (scheduling/scheduler.h). A refusal is returned here and no callback runs.
  absl::Status Submit(const std::shared_ptr<Work>& work, Callbacks callbacks) const;

  // A record for a call starting now, with the model id and trace filled in.
  RequestRecord Begin(std::string transport, std::string method, std::string peer, const TraceContext& trace) const;
  // What the request asked for (before it was validated) / what the work ran.
  static void Describe(const v1::PredictRequest& request, RequestRecord* record);
  static void Describe(const Work& work, RequestRecord* record);
  // Counts the call in equidiff_requests_total{method, code} and writes its log line.
  void Finished(RequestRecord record, const std::string& code) const;
  void Finished(RequestRecord record, const absl::Status& status) const;

 private:
  const ModelSlot* model_;
  Scheduler* scheduler_;
  Metrics* metrics_;
  const Limits limits_;
  RequestLog* log_ = nullptr;
  std::atomic<bool> serving_{false};
};

}  // namespace equidiff::server
