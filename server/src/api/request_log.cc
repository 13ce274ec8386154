#include "api/request_log.h"

#include <cmath>
#include <ctime>

#include "absl/strings/str_cat.h"
#include "nlohmann/json.hpp"

namespace equidiff::server {
namespace {

std::string Iso8601(std::chrono::system_clock::time_point t) {
  const auto ms = std::chrono::duration_cast<std::chrono::milliseconds>(t.time_since_epoch()).count();
  const std::time_t secs = static_cast<std::time_t>(ms / 1000);
  std::tm tm{};
  gmtime_r(&secs, &tm);
  char buf[40];
  std::strftime(buf, sizeof(buf), "%Y-%m-%dT%H:%M:%S", &tm);
  char out[48];
  std::snprintf(out, sizeof(out), "%s.%03dZ", buf, static_cast<int>(ms % 1000));
  return out;
}

double Round3(double v) { return std::round(v * 1000.0) / 1000.0; }

}  // namespace

std::string FormatRecord(const RequestRecord& r) {
  nlohmann::ordered_json j;
  j["time"] = Iso8601(r.time);
  j["transport"] = r.transport;
  j["method"] = r.method;
  j["peer"] = r.peer;
  j["code"] = r.code;
  if (r.http_status) j["http_status"] = r.http_status;
  j["targets"] = r.targets;
  j["samples"] = r.samples;
  j["sampler"] = r.sampler;
  j["rows"] = r.rows;
  j["queue_ms"] = Round3(r.queue_ms);
  j["context_ms"] = Round3(r.context_ms);
  j["diffusion_ms"] = Round3(r.diffusion_ms);
  j["total_ms"] = Round3(r.total_ms);
  j["model"] = r.model;
  j["trace_id"] = r.trace_id;
  j["span_id"] = r.span_id;
  if (!r.parent_span_id.empty()) j["parent_span_id"] = r.parent_span_id;
  return j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
}

RequestLog::RequestLog(Sink sink, Metrics* metrics, size_t capacity)
    : sink_(std::move(sink)), metrics_(metrics), capacity_(capacity), thread_([this] { Loop(); }) {}

absl::StatusOr<std::unique_ptr<RequestLog>> RequestLog::Open(const std::string& target, Metrics* metrics) {
  std::FILE* f = stderr;
  if (target != "stderr") {
    f = std::fopen(target.c_str(), "a");
    if (!f) return absl::InvalidArgumentError(absl::StrCat("--request_log ", target, ": cannot open for appending"));
  }
  auto log = std::make_unique<RequestLog>(
      [f](const std::string& lines) {
        std::fwrite(lines.data(), 1, lines.size(), f);
        std::fflush(f);
      },
      metrics);
  if (f != stderr) log->file_ = f;
  return log;
}

RequestLog::~RequestLog() {
  {
    std::lock_guard<std::mutex> l(mu_);
    stop_ = true;
  }
  cv_.notify_one();
  thread_.join();
  if (file_) std::fclose(file_);
}

void RequestLog::Add(RequestRecord record) {
  {
    std::lock_guard<std::mutex> l(mu_);
    if (queue_.size() >= capacity_) {
      if (metrics_) metrics_->RequestLogDropped();
      return;
    }
    queue_.push_back(std::move(record));
  }
  cv_.notify_one();
}

void RequestLog::Loop() {
  std::deque<RequestRecord> batch;
  for (;;) {
    bool stop;
    {
      std::unique_lock<std::mutex> l(mu_);
      cv_.wait(l, [&] { return stop_ || !queue_.empty(); });
      batch.swap(queue_);
      stop = stop_;
    }
    if (!batch.empty()) {
      std::string lines;
      for (const auto& r : batch) absl::StrAppend(&lines, FormatRecord(r), "\n");
      batch.clear();
      sink_(lines);  // outside the lock: a slow sink fills the queue, never blocks Add()
    }
    if (stop) {
      std::lock_guard<std::mutex> l(mu_);
      if (queue_.empty()) return;
    }
  }
}

}  // namespace equidiff::server
