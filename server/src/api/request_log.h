// Structured request logs: one JSON line per call (gRPC and HTTP alike), written by a thread of
// its own from a bounded queue. Add() never blocks on the sink: it formats nothing and takes a
// mutex only to append; when the queue is full the record is dropped and counted
// (equidiff_request_log_dropped_total). The line's fields are in docs/http-api.md.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include "absl/status/statusor.h"
#include "ops/metrics.h"

namespace equidiff::server {

struct RequestRecord {
  std::chrono::system_clock::time_point time;  // when the call ended (set by Predictor::Finished)
  std::chrono::steady_clock::time_point start = std::chrono::steady_clock::now();  // not logged
  std::string transport;  // "grpc" or "http"
  std::string method;     // "Predict", "PredictStream", "GetModelInfo"
  std::string peer;       // the client's address:port
  std::string code;       // the gRPC status name ("OK", "INVALID_ARGUMENT", ...)
  int http_status = 0;    // HTTP only
  int targets = 0, samples = 0, rows = 0;
  std::string sampler;    // "ddpm", "ddim-20"; empty when the request did not parse
  double queue_ms = 0, context_ms = 0, diffusion_ms = 0, total_ms = 0;
  std::string model;      // the model id (variant and weights SHA-256 prefix)
  std::string trace_id, span_id, parent_span_id;
};

// The record as one JSON object, no newline.
std::string FormatRecord(const RequestRecord& r);

class RequestLog {
 public:
  using Sink = std::function<void(const std::string& lines)>;  // called on the log thread only
  static constexpr size_t kDefaultCapacity = 4096;

  // `sink` receives complete lines (each ending in '\n'), several at a time.
  RequestLog(Sink sink, Metrics* metrics, size_t capacity = kDefaultCapacity);
  // "stderr" or a file path (appended to); errors name --request_log and the file.
  static absl::StatusOr<std::unique_ptr<RequestLog>> Open(const std::string& target, Metrics* metrics);
  ~RequestLog();  // writes what is queued, then joins

  // Queues the record, or drops it (and counts the drop) when `capacity` records are waiting.
  void Add(RequestRecord record);

 private:
  void Loop();
  Sink sink_;
  Metrics* metrics_;
  const size_t capacity_;
  std::mutex mu_;
  std::condition_variable cv_;
  std::deque<RequestRecord> queue_;
  bool stop_ = false;
  std::FILE* file_ = nullptr;  // owned when Open() opened a file
  std::thread thread_;
};

}  // namespace equidiff::server
