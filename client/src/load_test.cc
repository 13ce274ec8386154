#include "load_test.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <mutex>
#include <memory>
#include <numeric>
#include <map>
#include <thread>

#include "absl/strings/str_format.h"
#include "equidiff/stats.h"

namespace equidiff::client {
namespace {

using Clock = std::chrono::steady_clock;

constexpr int kHistogramBins = 20;

nlohmann::json LatencyJson(std::vector<double> v) {  // a copy: Percentile sorts it
  const double mean = v.empty() ? 0 : std::accumulate(v.begin(), v.end(), 0.0) / v.size();
  nlohmann::json j = {{"p50", Percentile(v, 0.5)}, {"p90", Percentile(v, 0.9)}, {"p95", Percentile(v, 0.95)},
                      {"p99", Percentile(v, 0.99)}};
  j["min"] = v.empty() ? 0 : v.front();
  j["avg"] = mean;
  j["max"] = v.empty() ? 0 : v.back();
  return j;
}

// kHistogramBins equal bins from the fastest to the slowest successful call.
nlohmann::json HistogramJson(const std::vector<double>& v) {
  std::vector<double> edges;
  std::vector<int64_t> counts(v.empty() ? 0 : kHistogramBins, 0);
  if (!v.empty()) {
    const auto [lo_it, hi_it] = std::minmax_element(v.begin(), v.end());
    const double lo = *lo_it, width = (*hi_it - lo) / kHistogramBins;
    for (int b = 0; b <= kHistogramBins; ++b) edges.push_back(lo + width * b);
    for (double x : v) counts[std::clamp(static_cast<int>((x - lo) / std::max(1e-12, width)), 0, kHistogramBins - 1)]++;
  }
  return {{"edges_ms", edges}, {"counts", counts}};
}

// Completions per status code in equal buckets over the window (about one a second, 10 to 60
// of them), extended past its end for the calls that finished late.
nlohmann::json TimelineJson(const std::vector<Completion>& done, double window_s) {
  const int base = std::clamp(static_cast<int>(std::lround(window_s)), 10, 60);
  const double bucket_s = window_s / base;
  double last = 0;
  for (const auto& c : done) last = std::max(last, c.t_s);
  const int buckets = std::max(base, static_cast<int>(last / bucket_s) + 1);
  std::map<std::string, std::vector<int64_t>> by_code;
  for (const auto& c : done) {
    auto& row = by_code[absl::StrFormat("%d", c.code)];
    row.resize(buckets, 0);
    row[std::clamp(static_cast<int>(c.t_s / bucket_s), 0, buckets - 1)]++;
  }
  return {{"bucket_s", bucket_s}, {"buckets", buckets}, {"by_status_code", by_code}};
}

int SamplesPerTarget(const v1::PredictRequest& r) { return r.samples_per_target() > 0 ? r.samples_per_target() : 20; }

const char* SamplerName(v1::Sampler s) { return s == v1::SAMPLER_DDIM ? "ddim" : "ddpm"; }

struct Call {
  grpc::ClientContext ctx;
  v1::PredictResponse response;
  Clock::time_point start;
  bool measured = false;
  int samples = 0;
};

}  // namespace

// The server's messages (server/src/scheduler.cc, batch_runner.cc; docs/admission.md) say
// where a call was refused; gRPC's own expiry says "Deadline Exceeded".
FailureKind ClassifyFailure(const grpc::Status& s) {
  const std::string& m = s.error_message();
  const bool not_started = m.find("not started") != std::string::npos || m.find("passed while queued") != std::string::npos;
  switch (s.error_code()) {
    case grpc::StatusCode::RESOURCE_EXHAUSTED:
      return FailureKind::kRefused;
    case grpc::StatusCode::DEADLINE_EXCEEDED:
      if (not_started) return FailureKind::kNotStarted;
      if (m.rfind("cannot finish before the deadline", 0) == 0) return FailureKind::kRefused;
      return FailureKind::kExpired;
    default:
      return FailureKind::kOther;
  }
}

const char* FailureKindName(FailureKind k) {
  switch (k) {
    case FailureKind::kRefused: return "refused";
    case FailureKind::kNotStarted: return "not_started";
    case FailureKind::kExpired: return "expired";
    case FailureKind::kOther: return "other";
  }
  return "other";
}

LoadSettings SettingsOf(const LoadOptions& o) {
  LoadSettings s;
  s.address = o.address;
  s.mode = o.rate > 0 ? "open loop" : "closed loop";
  s.concurrency = o.rate > 0 ? 0 : o.concurrency;
  s.rate = o.rate;
  s.duration_s = o.duration_s;
  s.warmup_s = o.warmup_s;
  s.deadline_s = o.deadline_s;
  s.scenes = static_cast<int>(o.requests.size());
  if (!o.requests.empty()) {
    const auto& r = o.requests.front();
    s.samples_per_target = SamplesPerTarget(r);
    s.sampler = SamplerName(r.sampler());
    s.ddim_steps = r.sampler() != v1::SAMPLER_DDIM ? 0 : r.ddim_steps() > 0 ? r.ddim_steps() : 20;  // 0 means 20
  }
  return s;
}

namespace {

// What one run's calls share. RunLoad returns only once `in_flight` is back to 0, and a callback
// touches nothing of it after that last decrement, so no callback outlives the state it uses.
//
// The run, not the callbacks, owns the calls, and RunLoad's own thread destroys them: a call's
// ClientContext holds a reference to the channel, and gRPC destroys a callback after it returns,
// on its own polling thread. Had the callback owned its call, that thread could drop the
// channel's last reference once RunLoad and its caller were gone, and a channel destroyed there
// frees the polling threads' completion queue under them (ASan caught the double free).
struct LoadRun {
  std::mutex mu;
  std::condition_variable cv;
  int64_t in_flight = 0;
  std::map<Call*, std::shared_ptr<Call>> outstanding;  // to cancel what is left past the last deadline
  std::vector<std::shared_ptr<Call>> finished;         // destroyed by RunLoad's thread
};

// Destroys the finished calls outside the run's lock (a ClientContext's destructor calls into gRPC).
void ReleaseFinished(LoadRun& run, std::unique_lock<std::mutex>& l) {
  std::vector<std::shared_ptr<Call>> finished;
  finished.swap(run.finished);
  l.unlock();
  finished.clear();
  l.lock();
}

// The measured call's outcome, under the run's lock.
void Record(const Call& call, const grpc::Status& status, Clock::time_point now, Clock::time_point measure_from,
            LoadReport& report) {
  if (!call.measured) return;
  ++report.completed;
  ++report.by_status[absl::StrFormat("%d", static_cast<int>(status.error_code()))];
  report.completions.push_back({std::chrono::duration<double>(now - measure_from).count(),
                                static_cast<int>(status.error_code())});
  const double ms = std::chrono::duration<double, std::milli>(now - call.start).count();
  if (!status.ok()) {
    report.error_latency_ms.push_back(ms);
    report.failure_latency_ms[ClassifyFailure(status)].push_back(ms);
    return;
  }
  ++report.ok;
  report.latency_ms.push_back(ms);
  report.samples += call.samples;
  report.server_queue_ms += call.response.timings().queue_ms();
  report.server_context_ms += call.response.timings().context_ms();
  report.server_diffusion_ms += call.response.timings().diffusion_ms();
}

}  // namespace

LoadReport RunLoad(const LoadOptions& o) {
  auto stub = v1::EquiDiff::NewStub(o.channel);
  LoadReport report;
  report.settings = SettingsOf(o);
  LoadRun run;
  std::atomic<size_t> next_request{0};
  const auto t0 = Clock::now();
  const auto measure_from = t0 + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(o.warmup_s));
  const auto end = measure_from + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(o.duration_s));
  std::function<void()> send;
  auto done = [&](Call* call, const grpc::Status& status) {
    const auto now = Clock::now();
    // Closed loop: the replacement is in flight before this call stops counting, so in_flight
    // cannot touch 0 (and let RunLoad return) while a replacement is still to be sent.
    if (o.rate <= 0 && now < end) send();
    std::lock_guard<std::mutex> l(run.mu);
    Record(*call, status, now, measure_from, report);
    auto owned = run.outstanding.extract(call);
    run.finished.push_back(std::move(owned.mapped()));
    --run.in_flight;
    run.cv.notify_all();  // under the lock: RunLoad cannot return (and destroy cv) before this
  };
  send = [&] {
    auto call = std::make_shared<Call>();
    const auto& req = o.requests[next_request++ % o.requests.size()];
    call->start = Clock::now();
    call->measured = call->start >= measure_from && call->start < end;
    call->samples = SamplesPerTarget(req) * std::max(1, req.target_ids_size());
    call->ctx.set_deadline(std::chrono::system_clock::now() +
                           std::chrono::duration_cast<std::chrono::system_clock::duration>(std::chrono::duration<double>(o.deadline_s)));
    {
      std::lock_guard<std::mutex> l(run.mu);
      ++run.in_flight;
      run.outstanding.emplace(call.get(), call);
      if (call->measured) ++report.sent;
      report.peak_calls_held =
          std::max(report.peak_calls_held, static_cast<int64_t>(run.outstanding.size() + run.finished.size()));
    }
    Call* raw = call.get();  // owned by run.outstanding until done() hands it to run.finished
    stub->async()->Predict(&raw->ctx, &req, &raw->response, [raw, &done](grpc::Status s) { done(raw, s); });
  };

  // Every 200 ms, while calls are sent and after: the finished calls are destroyed and progress
  // is printed. The open loop's sender does it between sends: left to the end of the run, the
  // finished calls (each holding its gRPC call's memory) grew the client by ~15 MB/s at 870
  // calls/s, and the fresh pages' faults cost more CPU than the calls themselves.
  auto last_print = Clock::now();
  auto tidy = [&](std::unique_lock<std::mutex>& l) {
    ReleaseFinished(run, l);
    if (o.progress && Clock::now() - last_print > std::chrono::seconds(1)) {
      last_print = Clock::now();
      const double el = std::chrono::duration<double>(last_print - t0).count();
      std::fprintf(stderr, "\r%.0f s: %lld done, %lld in flight%s   ", el, static_cast<long long>(report.completed),
                   static_cast<long long>(run.in_flight), last_print < measure_from ? " (warm-up)" : "");
    }
  };
  constexpr auto kTidyEvery = std::chrono::milliseconds(200);
  if (o.rate > 0) {
    const auto gap = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(1.0 / o.rate));
    auto at = t0;
    auto tidy_at = t0 + kTidyEvery;
    while (at < end) {
      std::this_thread::sleep_until(at);
      send();
      at += gap;
      if (Clock::now() >= tidy_at) {
        std::unique_lock<std::mutex> l(run.mu);
        tidy(l);
        tidy_at = Clock::now() + kTidyEvery;
      }
    }
  } else {
    for (int i = 0; i < o.concurrency; ++i) send();
  }
  // Then wait for the stragglers; calls still out 5 s past their deadline are cancelled, and
  // their callbacks (which gRPC then runs promptly) awaited.
  const auto cancel_at = end + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(o.deadline_s + 5));
  bool cancelled = false;
  std::unique_lock<std::mutex> l(run.mu);
  while (Clock::now() < end || run.in_flight > 0) {
    run.cv.wait_for(l, kTidyEvery);
    tidy(l);
    if (!cancelled && Clock::now() > cancel_at) {
      cancelled = true;
      std::vector<std::shared_ptr<Call>> left;
      for (const auto& [raw, c] : run.outstanding) left.push_back(c);
      l.unlock();  // a cancelled call's callback takes the lock
      for (const auto& c : left) c->ctx.TryCancel();
      l.lock();
    }
  }
  ReleaseFinished(run, l);
  l.unlock();
  if (o.progress) std::fprintf(stderr, "\n");
  report.window_s = o.duration_s;
  if (report.ok) {
    report.server_queue_ms /= report.ok;
    report.server_context_ms /= report.ok;
    report.server_diffusion_ms /= report.ok;
  }
  return report;
}

namespace {

// {"refused": {"count": n, "latency_ms": {...}}, ...} for every kind, zero counts included.
nlohmann::json FailuresJson(const std::map<FailureKind, std::vector<double>>& by_kind) {
  nlohmann::json j = nlohmann::json::object();
  for (FailureKind k : {FailureKind::kRefused, FailureKind::kNotStarted, FailureKind::kExpired, FailureKind::kOther}) {
    const auto it = by_kind.find(k);
    const std::vector<double> none;
    const auto& v = it == by_kind.end() ? none : it->second;
    j[FailureKindName(k)] = {{"count", v.size()}, {"latency_ms", LatencyJson(v)}};
  }
  return j;
}

}  // namespace

nlohmann::json LoadReport::ToJson() const {
  const LoadSettings& st = settings;
  nlohmann::json j = {{"sent", sent}, {"completed", completed}, {"ok", ok}, {"errors", completed - ok},
                      {"by_status_code", by_status}, {"window_s", window_s},
                      {"requests_per_s", completed / window_s}, {"samples_per_s", samples / window_s},
                      {"latency_ms", LatencyJson(latency_ms)}, {"latency_histogram", HistogramJson(latency_ms)},
                      {"error_latency_ms", LatencyJson(error_latency_ms)},
                      {"failures", FailuresJson(failure_latency_ms)},
                      {"timeline", TimelineJson(completions, window_s)},
                      {"server_ms", {{"queue", server_queue_ms}, {"context", server_context_ms}, {"diffusion", server_diffusion_ms}}},
                      {"peak_calls_held", peak_calls_held},
                      {"concurrency", st.concurrency}, {"rate", st.rate}};
  j["settings"] = {{"address", st.address}, {"mode", st.mode}, {"concurrency", st.concurrency}, {"rate", st.rate},
                   {"duration_s", st.duration_s}, {"warmup_s", st.warmup_s}, {"deadline_s", st.deadline_s},
                   {"scenes", st.scenes}, {"samples_per_target", st.samples_per_target}, {"sampler", st.sampler},
                   {"ddim_steps", st.ddim_steps}};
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
  s += "failures:";
  for (const auto& [kind, v] : j["failures"].items())
    absl::StrAppendFormat(&s, " %s=%d (p99 %.1f ms)", kind, v["count"].get<int>(), v["latency_ms"]["p99"].get<double>());
  s += "\nstatus codes:";
  for (const auto& [code, n] : by_status) absl::StrAppendFormat(&s, " %s=%lld", code, static_cast<long long>(n));
  s += "\nlatency histogram (ms):\n";
  const auto& edges = j["latency_histogram"]["edges_ms"];
  const auto& counts = j["latency_histogram"]["counts"];
  int64_t top = 0;
  for (const auto& c : counts) top = std::max(top, c.get<int64_t>());
  for (size_t b = 0; b < counts.size(); ++b) {
    const int64_t n = counts[b].get<int64_t>();
    absl::StrAppendFormat(&s, "  %8.1f - %8.1f | %-40s %d\n", edges[b].get<double>(), edges[b + 1].get<double>(),
                          std::string(top ? 40 * n / top : 0, '#'), n);
  }
  return s;
}

}  // namespace equidiff::client
