#include "ops/metrics.h"

#include "absl/strings/str_cat.h"

namespace equidiff::server {

Histogram::Histogram(std::vector<double> bounds) : bounds_(std::move(bounds)), counts_(bounds_.size() + 1, 0) {}

void Histogram::Observe(double v) {
  std::lock_guard<std::mutex> l(mu_);
  size_t i = 0;
  while (i < bounds_.size() && v > bounds_[i]) ++i;
  ++counts_[i];
  sum_ += v;
  ++count_;
}

std::string Histogram::Render(const std::string& name, const std::string& help) const {
  std::lock_guard<std::mutex> l(mu_);
  std::string out = absl::StrCat("# HELP ", name, " ", help, "\n# TYPE ", name, " histogram\n");
  uint64_t cum = 0;
  for (size_t i = 0; i < bounds_.size(); ++i) {
    cum += counts_[i];
    absl::StrAppend(&out, name, "_bucket{le=\"", bounds_[i], "\"} ", cum, "\n");
  }
  cum += counts_.back();
  absl::StrAppend(&out, name, "_bucket{le=\"+Inf\"} ", cum, "\n", name, "_sum ", sum_, "\n", name, "_count ", count_, "\n");
  return out;
}

static std::vector<double> Seconds() { return {0.001, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 30}; }

Metrics::Metrics()
    : queue_seconds_(Seconds()),
      compute_seconds_(Seconds()),
      step_seconds_({0.0001, 0.0005, 0.001, 0.005, 0.01, 0.05, 0.1, 0.5}),
      batch_rows_({1, 2, 5, 10, 20, 50, 100, 200, 500, 1000, 2000}) {}

void Metrics::RequestFinished(const std::string& code, const std::string& method) {
  std::lock_guard<std::mutex> l(mu_);
  ++requests_[{method, code}];
}

void Metrics::BatchStep(int rows, double seconds) {
  batch_rows_.Observe(rows);
  step_seconds_.Observe(seconds);
  ++steps_total_;
  sample_steps_total_ += rows;
}

std::string Metrics::Render() const {
  std::string out = "# HELP equidiff_requests_total Finished requests by method and gRPC status.\n"
                    "# TYPE equidiff_requests_total counter\n";
  {
    std::lock_guard<std::mutex> l(mu_);
    for (const auto& [key, n] : requests_)
      absl::StrAppend(&out, "equidiff_requests_total{method=\"", key.first, "\",code=\"", key.second, "\"} ", n, "\n");
  }
  absl::StrAppend(&out, "# HELP equidiff_engine_info How this server runs the model (always 1).\n"
                  "# TYPE equidiff_engine_info gauge\nequidiff_engine_info{precision=\"", engine_.precision,
                  "\",kernel_isa=\"", engine_.kernel_isa, "\",compute_threads=\"", engine_.compute_threads,
                  "\",step_threads=\"", engine_.step_threads, "\"} 1\n");
  {
    std::lock_guard<std::mutex> l(mu_);
    absl::StrAppend(&out, "# HELP equidiff_model_info The weights serving new calls (always 1; changes on a reload).\n"
                    "# TYPE equidiff_model_info gauge\nequidiff_model_info{model_version=\"", model_version_,
                    "\",weights_sha256=\"", weights_sha256_, "\"} 1\n");
  }
  absl::StrAppend(&out, "# HELP equidiff_model_reloads_total Weights reloads (admin RPC or SIGHUP) by result.\n"
                  "# TYPE equidiff_model_reloads_total counter\nequidiff_model_reloads_total{result=\"ok\"} ",
                  reloads_ok_.load(), "\nequidiff_model_reloads_total{result=\"failed\"} ", reloads_failed_.load(), "\n");
  out += queue_seconds_.Render("equidiff_queue_seconds", "Time from acceptance to the first diffusion step.");
  out += compute_seconds_.Render("equidiff_compute_seconds", "Time from the first diffusion step to the reply.");
  out += step_seconds_.Render("equidiff_step_seconds", "Duration of one batched diffusion step.");
  out += batch_rows_.Render("equidiff_batch_rows", "Sample rows in each batched diffusion step.");
  absl::StrAppend(&out, "# HELP equidiff_samples_total Trajectory samples completed (rate() gives samples/s).\n",
                  "# TYPE equidiff_samples_total counter\nequidiff_samples_total ", samples_total_.load(), "\n",
                  "# HELP equidiff_sample_steps_total Denoiser evaluations (rows x steps).\n",
                  "# TYPE equidiff_sample_steps_total counter\nequidiff_sample_steps_total ", sample_steps_total_.load(), "\n",
                  "# HELP equidiff_queue_depth Requests accepted and not yet started.\n",
                  "# TYPE equidiff_queue_depth gauge\nequidiff_queue_depth ", queue_depth_.load(), "\n",
                  "# HELP equidiff_active_rows Sample rows currently in diffusion.\n",
                  "# TYPE equidiff_active_rows gauge\nequidiff_active_rows ", active_rows_.load(), "\n",
                  "# HELP equidiff_admission_margin Factor admission enlarges its time estimates by (measured or --admission_margin).\n",
                  "# TYPE equidiff_admission_margin gauge\nequidiff_admission_margin ", admission_margin_.load(), "\n",
                  "# HELP equidiff_stream_buffered_bytes Stream messages waiting for their clients to read them.\n",
                  "# TYPE equidiff_stream_buffered_bytes gauge\nequidiff_stream_buffered_bytes ",
                  stream_buffered_bytes_.load(), "\n",
                  "# HELP equidiff_stream_snapshots_dropped_total Snapshots skipped because their client was not reading.\n",
                  "# TYPE equidiff_stream_snapshots_dropped_total counter\nequidiff_stream_snapshots_dropped_total ",
                  stream_snapshots_dropped_.load(), "\n",
                  "# HELP equidiff_contexts_prefetched_total Requests encoded while queued, off the compute threads.\n",
                  "# TYPE equidiff_contexts_prefetched_total counter\nequidiff_contexts_prefetched_total ",
                  contexts_prefetched_.load(), "\n",
                  "# HELP equidiff_request_log_dropped_total Request log lines dropped because the log's queue was full.\n",
                  "# TYPE equidiff_request_log_dropped_total counter\nequidiff_request_log_dropped_total ",
                  request_log_dropped_.load(), "\n");
  return out;
}

}  // namespace equidiff::server
