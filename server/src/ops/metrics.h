// Server metrics in the Prometheus text exposition format: requests by status, queue and
// compute time histograms, batch rows, queue depth, samples. Thread-safe; cheap to update.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <map>
#include <mutex>
#include <string>
#include <vector>

namespace equidiff::server {

class Histogram {
 public:
  explicit Histogram(std::vector<double> bounds);
  void Observe(double v);
  std::string Render(const std::string& name, const std::string& help) const;

 private:
  mutable std::mutex mu_;
  std::vector<double> bounds_;
  std::vector<uint64_t> counts_;
  double sum_ = 0;
  uint64_t count_ = 0;
};

// How the server runs the model, for GetModelInfo and the equidiff_engine_info metric.
struct EngineFacts {
  std::string precision;   // "fp32" / "bf16"
  std::string kernel_isa;  // "avx512f" / "avx2" / "baseline"
  int compute_threads = 0;
  int step_threads = 0;
};

class Metrics {
 public:
  Metrics();
  void RequestFinished(const std::string& code, const std::string& method);
  void QueueTime(double seconds) { queue_seconds_.Observe(seconds); }
  void RequestCompute(double seconds) { compute_seconds_.Observe(seconds); }
  void BatchStep(int rows, double seconds);
  void SamplesDone(int n) { samples_total_ += n; }
  void SetQueueDepth(int n) { queue_depth_ = n; }
  // Each compute thread adds the change in its own batch's rows, so the gauge is their sum.
  void AddActiveRows(int delta) { active_rows_ += delta; }
  void SetAdmissionMargin(double m) { admission_margin_ = m; }
  // Bytes of stream messages built and waiting for a client to read them.
  void AddStreamBufferedBytes(int64_t delta) { stream_buffered_bytes_ += delta; }
  void StreamSnapshotDropped() { stream_snapshots_dropped_ += 1; }
  void ContextPrefetched() { contexts_prefetched_ += 1; }
  // A request log line dropped because the log's queue was full (api/request_log.h).
  void RequestLogDropped() { request_log_dropped_ += 1; }
  // Set once before serving; rendered as equidiff_engine_info{...} 1.
  void SetEngineFacts(const EngineFacts& facts) { engine_ = facts; }
  // The weights serving now (ops/model_manager.h): equidiff_model_info{model_version,weights_sha256} 1.
  void SetModel(const std::string& model_version, const std::string& weights_sha256) {
    std::lock_guard<std::mutex> l(mu_);
    model_version_ = model_version;
    weights_sha256_ = weights_sha256;
  }
  // A weights reload ended: equidiff_model_reloads_total{result="ok"|"failed"}.
  void ModelReloaded(bool ok) { (ok ? reloads_ok_ : reloads_failed_) += 1; }
  std::string Render() const;

 private:
  mutable std::mutex mu_;
  EngineFacts engine_;
  std::string model_version_, weights_sha256_;  // under mu_
  std::atomic<uint64_t> reloads_ok_{0}, reloads_failed_{0};
  std::map<std::pair<std::string, std::string>, uint64_t> requests_;
  Histogram queue_seconds_, compute_seconds_, step_seconds_, batch_rows_;
  std::atomic<uint64_t> samples_total_{0}, steps_total_{0}, sample_steps_total_{0};
  std::atomic<int> queue_depth_{0}, active_rows_{0};
  std::atomic<double> admission_margin_{0};
  std::atomic<int64_t> stream_buffered_bytes_{0};
  std::atomic<uint64_t> stream_snapshots_dropped_{0};
  std::atomic<uint64_t> contexts_prefetched_{0};
  std::atomic<uint64_t> request_log_dropped_{0};
};

}  // namespace equidiff::server
