#include "scheduling/scheduler.h"

#include <algorithm>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "spdlog/spdlog.h"
#include "ops/thread_priority.h"
#include "scheduling/work_encoding.h"

namespace equidiff::server {

Scheduler::Scheduler(const Engine& engine, SchedulerOptions options, Metrics* metrics)
    : Scheduler(&engine, std::move(options), metrics) {}

Scheduler::Scheduler(SchedulerOptions options, Metrics* metrics) : Scheduler(nullptr, std::move(options), metrics) {}

Scheduler::Scheduler(const Engine* engine, SchedulerOptions options, Metrics* metrics)
    : engine_(engine),
      options_(options),
      metrics_(metrics),
      clock_(options.clock ? *options.clock : SteadyTime()),
      admission_({options.reject_late, options.admission_margin, std::max(1, options.compute_threads),
                  options.max_batch_rows},
                 clock_),
      queue_(options.max_queue_size, options.max_queue_work) {
  metrics_->SetAdmissionMargin(admission_.margin());
  for (int i = 0; i < std::max(1, options_.compute_threads); ++i) threads_.emplace_back([this, i] { Loop(i); });
  if (options_.prefetch_contexts) threads_.emplace_back([this] { PrefetchLoop(); });
}

Scheduler::~Scheduler() {
  {
    absl::MutexLock l(&mu_);
    accepting_ = false;
    stop_ = true;
  }
  work_cv_.SignalAll();
  prefetch_cv_.SignalAll();
  for (auto& t : threads_) t.join();
  completions_.Stop();  // the compute threads' last completions (aborted calls) run before we go
}

void Scheduler::LowerPriority(const char* thread) const {
  // The thread that made the scheduler may have asked for a short slice (main.cc does, for
  // gRPC's threads); the compute side takes the kernel's default, so that gRPC's preempt it.
  if (auto s = RequestThisThreadSlice(0); !s.ok())
    spdlog::warn("{} thread keeps its time slice: {}", thread, std::string(s.message()));
  if (auto s = LowerThisThreadPriority(options_.compute_nice); !s.ok())
    spdlog::warn("{} thread keeps its priority: {}", thread, std::string(s.message()));
  if (!options_.compute_idle_policy) return;
  if (auto s = MoveThisThreadToIdlePolicy(); !s.ok())
    spdlog::warn("{} thread keeps its scheduling policy: {}", thread, std::string(s.message()));
}

void Scheduler::PrefetchLoop() {
  LowerPriority("encoding");
  // The requests that will start within the next two batch-fulls of every compute thread.
  const int window = 2 * options_.max_batch_rows * std::max(1, options_.compute_threads);
  while (true) {
    std::shared_ptr<Work> next;
    {
      absl::MutexLock l(&mu_);
      while (!stop_ && !(next = queue_.ClaimForPrefetch(window))) prefetch_cv_.Wait(&mu_);
      if (stop_) return;
    }
    if (EnsureEncoded(*EngineOf(*next), clock_, *next).ok()) metrics_->ContextPrefetched();
  }
}

absl::Status Scheduler::Submit(std::shared_ptr<Work> work) {
  const PreparedRequest& r = work->request;
  if (work->total_rows() > options_.max_request_rows)
    return absl::ResourceExhaustedError(absl::StrCat("request has ", work->total_rows(), " sample rows (", r.targets.size(),
                                                     " targets x ", r.samples, " samples), more than --max_request_rows=",
                                                     options_.max_request_rows));
  if (work->streams() && work->total_rows() > options_.max_batch_rows)
    return absl::ResourceExhaustedError(absl::StrCat(
        "PredictStream runs all of its ", work->total_rows(), " sample rows in one batch so that every snapshot holds "
        "every sample, and a batch has --max_batch_rows=", options_.max_batch_rows,
        " rows: ask for fewer targets or samples, or use Predict"));
  const Engine* engine = EngineOf(*work);
  if (!engine) return absl::FailedPreconditionError("internal: a call reached the scheduler without its weights");
  auto schedule = engine->MakeSchedule(r.sampler);
  if (!schedule.ok()) return schedule.status();
  work->schedule = std::move(*schedule);
  {
    absl::MutexLock l(&mu_);
    if (!accepting_) return absl::UnavailableError("server is shutting down");
    work->accepted = clock_.Now();
    if (auto s = admission_.Judge(*work, AdmissionPoint::Arrival(queue_.work())); !s.ok()) return s;
    if (auto s = queue_.Push(std::move(work)); !s.ok()) return s;
    ++in_flight_;
    metrics_->SetQueueDepth(queue_.size());
  }
  work_cv_.Signal();
  prefetch_cv_.Signal();
  return absl::OkStatus();
}

int Scheduler::queue_depth() const {
  absl::MutexLock l(&mu_);
  return queue_.size();
}

bool Scheduler::Drain(Clock::time_point deadline) {
  absl::MutexLock l(&mu_);
  accepting_ = false;
  clock_.WaitUntil(idle_cv_, mu_, deadline, [this]() ABSL_NO_THREAD_SAFETY_ANALYSIS { return in_flight_ == 0; });
  const bool done = in_flight_ == 0;
  if (!done) stop_ = true;  // threads cancel their queued and active work and exit
  work_cv_.SignalAll();
  prefetch_cv_.SignalAll();
  return done;
}

void Scheduler::Finish(Work& work, const absl::Status& status) {
  // Calls that ran (or were refused on leaving the queue) say how good their admission estimate was.
  if (work.estimate_s > 0 && (status.ok() || status.code() == absl::StatusCode::kDeadlineExceeded)) {
    const double took_s = std::chrono::duration<double>(clock_.Now() - work.accepted).count();
    admission_.ObserveCall(work.projected_s > 0 ? work.projected_s : took_s, work.estimate_s);
    metrics_->SetAdmissionMargin(admission_.margin());
  }
  if (work.deadline_passed) admission_.ObserveDeadlineLead(work.client_deadline_lead_s);
  // The call counts as in flight until its reply is delivered, so Drain waits for that too.
  Run([this, keep = work.shared_from_this(), status] {
    if (keep->on_done) keep->on_done(status, *keep);
    absl::MutexLock l(&mu_);
    if (--in_flight_ == 0) idle_cv_.SignalAll();
  });
}

void Scheduler::Deliver(std::shared_ptr<Work> work, int iteration, int next_k, int64_t bytes,
                        Work::States&& states) {
  Run([work = std::move(work), iteration, next_k, bytes, states = std::move(states)] {
    work->on_snapshot(*work, iteration, next_k, states);
    work->snapshot_bytes_queued.fetch_sub(bytes);
  });
}

void Scheduler::Run(std::function<void()> completion) {
  if (options_.complete_on_compute_thread) completion();
  else completions_.Post(std::move(completion));
}

// An idle thread sleeps until a request arrives, then gives concurrent requests a moment
// (max_queue_delay_ms) to arrive and share the first step.
void Scheduler::WaitForRequests() {
  while (!stop_ && queue_.empty()) work_cv_.Wait(&mu_);
  if (stop_ || options_.max_queue_delay_ms <= 0) return;
  const auto until = queue_.front().accepted + std::chrono::duration_cast<Clock::duration>(
                                                   std::chrono::duration<double, std::milli>(options_.max_queue_delay_ms));
  clock_.WaitUntil(work_cv_, mu_, until, [this]() ABSL_NO_THREAD_SAFETY_ANALYSIS {
    return stop_ || queue_.rows() >= options_.max_batch_rows;
  });
}

Scheduler::Intake Scheduler::TakeRequests(const BatchRunner& runner) {
  absl::MutexLock l(&mu_);
  if (runner.idle()) WaitForRequests();
  Intake in;
  in.stopping = stop_;
  if (stop_) {
    in.fresh = queue_.TakeAll();
  } else {
    in.fresh = queue_.TakeDropped(clock_.Now());
    for (auto& w : queue_.TakeForRoom(runner.room(), runner.max_new_requests())) in.fresh.push_back(std::move(w));
  }
  metrics_->SetQueueDepth(queue_.size());
  if (!in.fresh.empty()) prefetch_cv_.Signal();  // the prefetch window moved
  return in;
}

void Scheduler::Loop(int thread_index) {
  LowerPriority("compute");  // before the runner starts its step threads, which inherit it
  BatchRunner runner(engine_, thread_index, options_.max_batch_rows, options_.step_threads, metrics_, clock_,
                     &admission_, [this](Work& w, const absl::Status& s) { Finish(w, s); },
                     [this](std::shared_ptr<Work> w, int iteration, int next_k, int64_t bytes,
                            Work::States&& states) {
                       Deliver(std::move(w), iteration, next_k, bytes, std::move(states));
                     },
                     options_.after_step);
  while (true) {
    Intake in = TakeRequests(runner);
    if (in.stopping) {
      for (auto& w : in.fresh) Finish(*w, absl::UnavailableError("server shut down before the request ran"));
      runner.AbortAll(absl::UnavailableError("server shut down during diffusion"));
      break;
    }
    for (auto& w : in.fresh) runner.Start(std::move(w));
    runner.FillRows();
    if (runner.rows() == 0) {
      runner.NoteIdle();
      continue;
    }
    runner.Step();
  }
  spdlog::debug("compute thread {} stopped", thread_index);
}

}  // namespace equidiff::server
