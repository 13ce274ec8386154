// Iteration-level batching across requests. Each compute thread owns a BatchRunner (a
// DiffusionBatch of at most max_batch_rows sample rows); between two diffusion steps it removes
// finished, cancelled and expired rows and admits rows of queued requests, so a new request
// joins a running batch at the next step instead of waiting for the batch to drain. Scenes are
// encoded once, when their request is admitted. Results do not depend on batching (tested bit
// for bit).
#pragma once

#include <atomic>
#include <functional>
#include <memory>
#include <thread>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"
#include "scheduling/admission_policy.h"
#include "scheduling/batch_runner.h"
#include "scheduling/completion_executor.h"
#include "equidiff/engine.h"
#include "ops/metrics.h"
#include "scheduling/request_queue.h"
#include "scheduling/work.h"

namespace equidiff::server {

struct SchedulerOptions {
  int max_batch_rows = 320;
  // When a thread is idle, how long it may wait for more requests to fill its first batch.
  double max_queue_delay_ms = 0;
  int max_queue_size = 256;  // requests accepted but not yet admitted
  // Work bound of that queue, in row-steps (sample rows x sampler iterations): what it will
  // cost to run, whatever the mix of samplers (a DDPM row is 200, a DDIM-20 row 20).
  int64_t max_queue_work = 800000;
  int max_request_rows = 2000;  // targets x samples_per_target of one request
  // Refuse at admission a request whose estimated completion (from the measured step rate)
  // is past its deadline, rather than letting it die mid-diffusion.
  bool reject_late = true;
  // > 0: every estimate is enlarged by this factor; 0: by the measured one (estimate_margin.h).
  double admission_margin = 0;
  int compute_threads = 1;
  int step_threads = 1;  // threads that share each compute thread's diffusion steps
  // Encode queued requests on a thread of their own while the batches step, instead of on the
  // compute thread when each starts (which stalls every row of its batch meanwhile).
  bool prefetch_contexts = true;
  // Added to the nice value of the compute threads (and so of their step threads) and of the
  // encoding thread: the gRPC threads then preempt them (thread_priority.h). 0: same priority.
  int compute_nice = 0;
  // Run those same threads under SCHED_IDLE, so that a gRPC thread that wakes takes the core at
  // once instead of after the running compute thread's slice (thread_priority.h).
  bool compute_idle_policy = false;
  const TimeSource* clock = nullptr;  // nullptr: the steady clock
  // Runs on the compute thread right after each diffusion step, with the step's rows. Tests
  // on a ManualClock advance it here by a simulated step time.
  std::function<void(int rows)> after_step;
  // Build and deliver replies and snapshots on the compute thread itself, as before the
  // completion thread: only bench/completion_bench's baseline sets it.
  bool complete_on_compute_thread = false;
};

class Scheduler {
 public:
  // Every work without an engine of its own (Work::engine) runs on `engine` (tests).
  Scheduler(const Engine& engine, SchedulerOptions options, Metrics* metrics);
  // Every work must carry its engine (the server: model_slot.h), so weights can be reloaded;
  // one without gets FAILED_PRECONDITION at Submit.
  Scheduler(SchedulerOptions options, Metrics* metrics);
  ~Scheduler();  // cancels whatever is left and joins the threads

  // RESOURCE_EXHAUSTED when the request has too many rows or the queue is full (by count or
  // work), DEADLINE_EXCEEDED when it cannot finish before its deadline (the message gives the
  // estimate), UNAVAILABLE once draining has begun.
  absl::Status Submit(std::shared_ptr<Work> work);
  // Stops accepting; waits until every accepted request has finished or `deadline` passes,
  // then cancels the rest (UNAVAILABLE). Returns true if everything finished in time.
  bool Drain(Clock::time_point deadline);
  int queue_depth() const;
  const TimeSource& clock() const { return clock_; }

 private:
  // What one compute thread takes from the queue before its next step.
  struct Intake {
    std::vector<std::shared_ptr<Work>> fresh;  // to start, or to reject (expired, cancelled)
    bool stopping = false;
  };
  Scheduler(const Engine* engine, SchedulerOptions options, Metrics* metrics);
  void Loop(int thread_index);
  // Gives the calling (compute or encoding) thread the kernel's default time slice, then the
  // nice increment and policy of the options: below the gRPC threads (thread_priority.h).
  void LowerPriority(const char* thread) const;
  void PrefetchLoop();  // the prefetch thread: encodes queued requests, earliest first
  Intake TakeRequests(const BatchRunner& runner);
  void WaitForRequests() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void Finish(Work& work, const absl::Status& status);
  void Deliver(std::shared_ptr<Work> work, int iteration, int next_k, int64_t bytes, Work::States&& states);
  void Run(std::function<void()> completion);  // on the completion thread (or inline: options)
  const Engine* EngineOf(const Work& w) const { return w.engine ? w.engine.get() : engine_; }

  const Engine* const engine_;  // for works without one; nullptr: none
  const SchedulerOptions options_;
  Metrics* metrics_;
  const TimeSource& clock_;
  AdmissionPolicy admission_;
  mutable absl::Mutex mu_;
  absl::CondVar work_cv_;  // a request arrived, or stop_
  absl::CondVar idle_cv_;  // in_flight_ reached 0
  absl::CondVar prefetch_cv_;  // a request was queued or the queue moved, or stop_
  RequestQueue queue_ ABSL_GUARDED_BY(mu_);
  int in_flight_ ABSL_GUARDED_BY(mu_) = 0;  // accepted and not finished
  bool accepting_ ABSL_GUARDED_BY(mu_) = true;
  bool stop_ ABSL_GUARDED_BY(mu_) = false;
  std::vector<std::thread> threads_;  // compute threads, then the prefetch thread
  // Replies and snapshots are built and delivered here, off the compute threads.
  CompletionExecutor completions_;
};

}  // namespace equidiff::server
