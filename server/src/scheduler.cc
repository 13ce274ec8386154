#include "scheduler.h"

#include <algorithm>

#include "spdlog/spdlog.h"

namespace equidiff::server {

Scheduler::Scheduler(const Engine& engine, SchedulerOptions options, Metrics* metrics)
    : engine_(engine),
      options_(options),
      metrics_(metrics),
      clock_(options.clock ? *options.clock : SteadyTime()),
      queue_(options.max_queue_size) {
  for (int i = 0; i < std::max(1, options_.compute_threads); ++i) threads_.emplace_back([this, i] { Loop(i); });
}

Scheduler::~Scheduler() {
  {
    absl::MutexLock l(&mu_);
    accepting_ = false;
    stop_ = true;
  }
  work_cv_.SignalAll();
  for (auto& t : threads_) t.join();
}

absl::Status Scheduler::Submit(std::shared_ptr<Work> work) {
  {
    absl::MutexLock l(&mu_);
    if (!accepting_) return absl::UnavailableError("server is shutting down");
    work->accepted = clock_.Now();
    if (auto s = queue_.Push(std::move(work)); !s.ok()) return s;
    ++in_flight_;
    metrics_->SetQueueDepth(queue_.size());
  }
  work_cv_.Signal();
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
  return done;
}

void Scheduler::Finish(Work& work, const absl::Status& status) {
  if (work.on_done) work.on_done(status, work);
  absl::MutexLock l(&mu_);
  if (--in_flight_ == 0) idle_cv_.SignalAll();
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
    for (auto& w : queue_.TakeForRoom(runner.room())) in.fresh.push_back(std::move(w));
  }
  metrics_->SetQueueDepth(queue_.size());
  return in;
}

void Scheduler::Loop(int thread_index) {
  BatchRunner runner(engine_, options_.max_batch_rows, options_.step_threads, metrics_, clock_,
                     [this](Work& w, const absl::Status& s) { Finish(w, s); });
  while (true) {
    Intake in = TakeRequests(runner);
    if (in.stopping) {
      for (auto& w : in.fresh) Finish(*w, absl::UnavailableError("server shut down before the request ran"));
      runner.AbortAll(absl::UnavailableError("server shut down during diffusion"));
      break;
    }
    for (auto& w : in.fresh) runner.Start(std::move(w));
    runner.FillRows();
    if (runner.rows() == 0) continue;
    runner.Step();
  }
  spdlog::debug("compute thread {} stopped", thread_index);
}

}  // namespace equidiff::server
