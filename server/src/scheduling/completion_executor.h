// Runs the scheduler's completions on a thread of its own, in the order they were posted: each
// call's reply building and delivery (Work::on_done: statistics, the proto, serialisation, the
// gRPC or HTTP write) and each streamed snapshot (Work::on_snapshot). So a compute thread hands a
// finished call over and goes straight back to stepping, and the other rows of its batch do not
// wait while one reply is built (docs/architecture.md#invariants).
//
// One thread keeps every call's snapshots in order and before its reply. Posting never blocks.
// The queue is bounded by the calls in flight (the scheduler's queue limits) and, for streams,
// by at most one pending snapshot per call (BatchRunner skips a snapshot while the last one is
// still pending, as it skips one when the client is not reading).
// std::mutex rather than absl::Mutex: ThreadSanitizer sees it (Debian's abseil is not built for
// it), so completion_executor_test runs under TSan (scripts/test.sh).
#pragma once

#include <condition_variable>
#include <deque>
#include <functional>
#include <mutex>
#include <thread>

namespace equidiff::server {

class CompletionExecutor {
 public:
  CompletionExecutor();
  // Runs what is still posted, then joins the thread.
  ~CompletionExecutor();
  CompletionExecutor(const CompletionExecutor&) = delete;
  CompletionExecutor& operator=(const CompletionExecutor&) = delete;

  void Post(std::function<void()> task);
  // Runs what is posted and joins; later Posts run on the caller's thread. Idempotent.
  void Stop();
  int pending() const;

 private:
  void Loop();

  mutable std::mutex mu_;
  std::condition_variable posted_;               // a task arrived, or stopping_
  std::deque<std::function<void()>> tasks_;      // under mu_
  bool stopping_ = false, stopped_ = false;      // under mu_
  std::thread thread_;
};

}  // namespace equidiff::server
