#include "load_test.h"

#include <algorithm>
#include <numeric>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <mutex>
#include <thread>

#include "absl/strings/str_format.h"
#include "grpcpp/grpcpp.h"

namespace equidiff::client {
namespace {

using Clock = std::chrono::steady_clock;

double Percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const double pos = q * (v.size() - 1);
  const size_t lo = static_cast<size_t>(pos);
  const size_t hi = std::min(lo + 1, v.size() - 1);
  return v[lo] + (pos - lo) * (v[hi] - v[lo]);
}

struct Call {
  grpc::ClientContext ctx;
  v1::PredictResponse response;
  Clock::time_point start;
  bool measured = false;
  int samples = 0;
};

}  // namespace

LoadReport RunLoad(const LoadOptions& o) {
  grpc::ChannelArguments args;
  args.SetLoadBalancingPolicyName("round_robin");
  auto channel = grpc::CreateCustomChannel(o.target, grpc::InsecureChannelCredentials(), args);
  auto stub = v1::EquiDiff::NewStub(channel);
  LoadReport report;
  std::mutex mu;
  std::condition_variable cv;
  int64_t in_flight = 0;
  std::atomic<size_t> next_request{0};
  const auto t0 = Clock::now();
  const auto measure_from = t0 + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(o.warmup_s));
  const auto end = measure_from + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(o.duration_s));
  std::function<void()> send;
  auto done = [&](Call* call, grpc::Status status) {
    const auto now = Clock::now();
    {
      std::lock_guard<std::mutex> l(mu);
      --in_flight;
      if (call->measured) {
        ++report.completed;
        ++report.by_status[absl::StrFormat("%d", static_cast<int>(status.error_code()))];
        if (status.ok()) {
          ++report.ok;
          report.latency_ms.push_back(std::chrono::duration<double, std::milli>(now - call->start).count());
          report.samples += call->samples;
          report.server_queue_ms += call->response.timings().queue_ms();
          report.server_context_ms += call->response.timings().context_ms();
          report.server_diffusion_ms += call->response.timings().diffusion_ms();
        }
      }
    }
    delete call;
    if (o.rate <= 0 && now < end) send();  // closed loop: replace the finished request
    cv.notify_all();
  };
  send = [&] {
    auto* call = new Call();
    const auto& req = o.requests[next_request++ % o.requests.size()];
    call->start = Clock::now();
    call->measured = call->start >= measure_from && call->start < end;
    call->samples = req.samples_per_target() * std::max(1, req.target_ids_size());
    call->ctx.set_deadline(std::chrono::system_clock::now() +
                           std::chrono::duration_cast<std::chrono::system_clock::duration>(std::chrono::duration<double>(o.deadline_s)));
    {
      std::lock_guard<std::mutex> l(mu);
      ++in_flight;
      if (call->measured) ++report.sent;
    }
    stub->async()->Predict(&call->ctx, &req, &call->response, [call, &done](grpc::Status s) { done(call, s); });
  };

  if (o.rate > 0) {
    const auto gap = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(1.0 / o.rate));
    auto at = t0;
    while (at < end) {
      std::this_thread::sleep_until(at);
      send();
      at += gap;
    }
  } else {
    for (int i = 0; i < o.concurrency; ++i) send();
  }
  // Progress while the run lasts, then wait for the stragglers.
  auto last_print = Clock::now();
  std::unique_lock<std::mutex> l(mu);
  while (Clock::now() < end || in_flight > 0) {
    cv.wait_for(l, std::chrono::milliseconds(200));
    if (o.progress && Clock::now() - last_print > std::chrono::seconds(1)) {
      last_print = Clock::now();
      const double el = std::chrono::duration<double>(last_print - t0).count();
      std::fprintf(stderr, "\r%.0f s: %lld done, %lld in flight%s   ", el, static_cast<long long>(report.completed),
                   static_cast<long long>(in_flight), last_print < measure_from ? " (warm-up)" : "");
    }
    if (Clock::now() > end + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(o.deadline_s + 5))) break;
  }
  if (o.progress) std::fprintf(stderr, "\n");
  report.window_s = o.duration_s;
  if (report.ok) {
    report.server_queue_ms /= report.ok;
    report.server_context_ms /= report.ok;
    report.server_diffusion_ms /= report.ok;
  }
  return report;
}

nlohmann::json LoadReport::ToJson() const {
  nlohmann::json j = {{"sent", sent}, {"completed", completed}, {"ok", ok}, {"by_status_code", by_status},
                      {"window_s", window_s}, {"requests_per_s", completed / window_s},
                      {"samples_per_s", samples / window_s},
                      {"latency_ms", {{"min", latency_ms.empty() ? 0 : *std::min_element(latency_ms.begin(), latency_ms.end())},
                                      {"avg", latency_ms.empty() ? 0 : std::accumulate(latency_ms.begin(), latency_ms.end(), 0.0) / latency_ms.size()},
                                      {"p50", Percentile(latency_ms, 0.5)}, {"p90", Percentile(latency_ms, 0.9)},
                                      {"p95", Percentile(latency_ms, 0.95)}, {"p99", Percentile(latency_ms, 0.99)},
                                      {"max", latency_ms.empty() ? 0 : *std::max_element(latency_ms.begin(), latency_ms.end())}}},
                      {"server_ms", {{"queue", server_queue_ms}, {"context", server_context_ms}, {"diffusion", server_diffusion_ms}}}};
  return j;
}

std::string LoadReport::ToText() const {
  const auto j = ToJson();
  std::string s = absl::StrFormat("requests: %lld sent, %lld completed, %lld OK in %.1f s\n", static_cast<long long>(sent),
                                  static_cast<long long>(completed), static_cast<long long>(ok), window_s);
  absl::StrAppendFormat(&s, "throughput: %.2f requests/s, %.1f samples/s\n", j["requests_per_s"].get<double>(),
                        j["samples_per_s"].get<double>());
  const auto& l = j["latency_ms"];
  absl::StrAppendFormat(&s, "latency ms: min %.1f avg %.1f p50 %.1f p90 %.1f p95 %.1f p99 %.1f max %.1f\n",
                        l["min"].get<double>(), l["avg"].get<double>(), l["p50"].get<double>(), l["p90"].get<double>(),
                        l["p95"].get<double>(), l["p99"].get<double>(), l["max"].get<double>());
  absl::StrAppendFormat(&s, "server split ms (mean): queue %.1f, context %.1f, diffusion %.1f\n", server_queue_ms,
                        server_context_ms, server_diffusion_ms);
  s += "status codes:";
  for (const auto& [code, n] : by_status) absl::StrAppendFormat(&s, " %s=%lld", code, static_cast<long long>(n));
  s += "\nlatency histogram (ms):\n";
  if (!latency_ms.empty()) {
    const double hi = *std::max_element(latency_ms.begin(), latency_ms.end());
    const double lo = *std::min_element(latency_ms.begin(), latency_ms.end());
    const int bins = 10;
    std::vector<int> count(bins, 0);
    for (double v : latency_ms) count[std::min(bins - 1, static_cast<int>((v - lo) / std::max(1e-9, hi - lo) * bins))]++;
    const int top = *std::max_element(count.begin(), count.end());
    for (int b = 0; b < bins; ++b)
      absl::StrAppendFormat(&s, "  %8.1f - %8.1f | %-40s %d\n", lo + (hi - lo) * b / bins, lo + (hi - lo) * (b + 1) / bins,
                            std::string(top ? 40 * count[b] / top : 0, '#'), count[b]);
  }
  return s;
}

}  // namespace equidiff::client
