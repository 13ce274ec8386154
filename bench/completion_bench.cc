// The step loop with return_samples on, replies built on the compute thread (the baseline:
// SchedulerOptions::complete_on_compute_thread) against replies built on the completion thread
// (the default), alternating, in one run. Real parts throughout: the shipped weights, the
// example request parsed by the API's ParseRequest, replies built by BuildResponse and
// serialised as the gRPC handler does. CLIENTS threads each keep one call in flight (closed
// loop); every call asks for each of the example's agents with a full history as a target with SAMPLES samples, DDIM-10.
// Reports calls/s and the compute thread's step-to-step interval (median, p99: a reply built
// between two steps lengthens the interval for every row of the batch).
// usage: completion_bench WEIGHTS REQUEST_JSON [seconds=5] [rounds=3] [clients=4] [samples=16]
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <optional>
#include <future>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "absl/synchronization/mutex.h"
#include "api/request_parser.h"
#include "api/response_builder.h"
#include "equidiff/engine.h"
#include "google/protobuf/util/json_util.h"
#include "ops/metrics.h"
#include "scheduling/scheduler.h"

namespace {

using namespace equidiff;
using namespace equidiff::server;
using SteadyClock = std::chrono::steady_clock;

struct Result {
  double calls_per_s = 0, interval_p50_ms = 0, interval_p99_ms = 0;
};

// Step-to-step intervals seen by the after_step hook (compute thread), in ms.
class StepIntervals {
 public:
  void Note() {
    const auto now = SteadyClock::now();
    absl::MutexLock l(&mu_);
    if (last_) ms_.push_back(std::chrono::duration<double, std::milli>(now - *last_).count());
    last_ = now;
  }
  std::vector<double> Take() {
    absl::MutexLock l(&mu_);
    return std::move(ms_);
  }

 private:
  absl::Mutex mu_;
  std::optional<SteadyClock::time_point> last_;
  std::vector<double> ms_;
};

double Quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(q * v.size()))];
}

// One call: parsed from the example, pinned to `engine`, its reply built and serialised in on_done.
std::shared_ptr<Work> MakeCall(const v1::PredictRequest& request, const Engine& engine, uint64_t seed,
                               std::promise<void>* done) {
  auto prepared = ParseRequest(request, engine.config(), Limits{});
  if (!prepared.ok()) {
    std::fprintf(stderr, "request: %s\n", std::string(prepared.status().message()).c_str());
    std::exit(1);
  }
  auto w = std::make_shared<Work>();
  w->request = std::move(*prepared);
  w->request.seed = seed;
  const double dt = engine.config().dt;
  w->on_done = [done, dt](const absl::Status& s, Work& work) {
    v1::PredictResponse reply;
    absl::Status built = s.ok() ? BuildResponse(work, dt, "bench", &reply) : s;
    std::string wire;
    if (built.ok()) reply.SerializeToString(&wire);
    if (!built.ok()) std::fprintf(stderr, "call failed: %s\n", built.ToString().c_str());
    done->set_value();
  };
  return w;
}

Result RunOnce(const Engine& engine, const v1::PredictRequest& request, bool inline_replies, double seconds,
               int clients) {
  StepIntervals intervals;
  Metrics metrics;
  SchedulerOptions o;
  o.compute_threads = 1;
  o.step_threads = std::max(1u, std::thread::hardware_concurrency());
  o.reject_late = false;
  o.complete_on_compute_thread = inline_replies;
  o.after_step = [&](int) { intervals.Note(); };
  Scheduler scheduler(engine, o, &metrics);
  std::atomic<int64_t> calls{0};
  std::atomic<bool> stop{false};
  std::vector<std::thread> drivers;
  for (int c = 0; c < clients; ++c)
    drivers.emplace_back([&, c] {
      for (uint64_t seed = c * 1000003ull; !stop; ++seed) {
        std::promise<void> done;
        auto w = MakeCall(request, engine, seed, &done);
        if (!scheduler.Submit(w).ok()) std::exit(1);
        done.get_future().wait();
        ++calls;
      }
    });
  std::this_thread::sleep_for(std::chrono::duration<double>(seconds / 5));  // warm up: batch full
  intervals.Take();
  const int64_t start_calls = calls;
  const auto start = SteadyClock::now();
  std::this_thread::sleep_for(std::chrono::duration<double>(seconds));
  const double took = std::chrono::duration<double>(SteadyClock::now() - start).count();
  const int64_t n = calls - start_calls;
  std::vector<double> ms = intervals.Take();
  stop = true;
  for (auto& t : drivers) t.join();
  return {n / took, Quantile(ms, 0.5), Quantile(ms, 0.99)};
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: %s WEIGHTS REQUEST_JSON [seconds=5] [rounds=3] [clients=4] [samples=16]\n", argv[0]);
    return 2;
  }
  const double seconds = argc > 3 ? std::atof(argv[3]) : 5;
  const int rounds = argc > 4 ? std::atoi(argv[4]) : 3, clients = argc > 5 ? std::atoi(argv[5]) : 4;
  const int samples = argc > 6 ? std::atoi(argv[6]) : 16;
  auto engine = Engine::Load(argv[1], {Precision::kBf16});
  if (!engine.ok()) {
    std::fprintf(stderr, "%s\n", std::string(engine.status().message()).c_str());
    return 1;
  }
  std::ifstream in(argv[2]);
  std::stringstream json;
  json << in.rdbuf();
  v1::PredictRequest request;
  if (!google::protobuf::util::JsonStringToMessage(json.str(), &request).ok()) {
    std::fprintf(stderr, "%s: not a PredictRequest in JSON\n", argv[2]);
    return 2;
  }
  request.clear_target_ids();
  for (const auto& a : request.agents())  // every agent with a full history (3 s at 5 Hz) is a target
    if (a.history_size() >= 15) request.add_target_ids(a.id());
  request.set_samples_per_target(samples);
  request.set_sampler(v1::SAMPLER_DDIM);
  request.set_ddim_steps(10);
  request.set_return_samples(true);
  std::printf("# %d targets x %d samples, DDIM-10, return_samples, %d clients, %s, %.0f s a run\n",
              request.target_ids_size(), samples, clients, PrecisionName((*engine)->precision()), seconds);
  std::printf("%-22s %10s %16s %16s\n", "replies built on", "calls/s", "step p50 (ms)", "step p99 (ms)");
  std::vector<double> inline_rate, thread_rate;
  for (int r = 0; r < rounds; ++r)
    for (bool inline_replies : {true, false}) {
      const Result res = RunOnce(**engine, request, inline_replies, seconds, clients);
      (inline_replies ? inline_rate : thread_rate).push_back(res.calls_per_s);
      std::printf("%-22s %10.1f %16.3f %16.3f\n", inline_replies ? "compute thread" : "completion thread",
                  res.calls_per_s, res.interval_p50_ms, res.interval_p99_ms);
      std::fflush(stdout);
    }
  std::printf("calls/s, completion thread / compute thread (median of %d): %.3f\n", rounds,
              Quantile(thread_rate, 0.5) / Quantile(inline_rate, 0.5));
  return 0;
}
