// Iteration-level batching across requests. Each compute thread owns a DiffusionBatch of at
// most max_batch_rows sample rows; between two diffusion steps it removes finished, cancelled
// and expired rows and admits rows of queued requests, so a new request joins a running batch
// at the next step instead of waiting for the batch to drain. Scenes are encoded once, when
// their request is admitted. Results do not depend on batching (tested bit for bit).
#pragma once

#include <condition_variable>
#include <deque>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

#include "equidiff/engine.h"
#include "metrics.h"
#include "work.h"

namespace equidiff::server {

struct SchedulerOptions {
  int max_batch_rows = 320;
  // When a thread is idle, how long it may wait for more requests to fill its first batch.
  double max_queue_delay_ms = 2.0;
  int max_queue_size = 256;  // requests accepted but not yet admitted
  int compute_threads = 1;
  int step_threads = 1;  // threads that share each compute thread's diffusion steps
};

class Scheduler {
 public:
  Scheduler(const Engine& engine, SchedulerOptions options, Metrics* metrics);
  ~Scheduler();  // cancels whatever is left and joins the threads

  // RESOURCE_EXHAUSTED when the queue is full, UNAVAILABLE once draining has begun.
  absl::Status Submit(std::shared_ptr<Work> work);
  // Stops accepting; waits until every accepted request has finished or `deadline` passes,
  // then cancels the rest (UNAVAILABLE). Returns true if everything finished in time.
  bool Drain(Clock::time_point deadline);
  int queue_depth() const;

 private:
  void Loop(int thread_index);
  void Admit(std::shared_ptr<Work>& work, DiffusionBatch& batch, std::vector<std::shared_ptr<Work>>& active);
  void Finish(Work& work, DiffusionBatch& batch, const absl::Status& status);

  const Engine& engine_;
  const SchedulerOptions options_;
  Metrics* metrics_;
  mutable std::mutex mu_;
  std::condition_variable cv_, idle_cv_;
  std::deque<std::shared_ptr<Work>> queue_;
  int in_flight_ = 0;  // accepted and not finished
  bool accepting_ = true, stop_ = false;
  std::vector<std::thread> threads_;
};

}  // namespace equidiff::server
