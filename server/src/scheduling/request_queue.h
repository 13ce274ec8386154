// Requests accepted but not yet started, in arrival order, bounded by count and by work
// (sample rows x sampler iterations: what the queue will cost to run). Not thread-safe: the
// scheduler holds its lock around every call.
#pragma once

#include <cstdint>
#include <deque>
#include <memory>
#include <vector>

#include "absl/status/status.h"
#include "scheduling/work.h"

namespace equidiff::server {

class RequestQueue {
 public:
  RequestQueue(int max_requests, int64_t max_work) : max_requests_(max_requests), max_work_(max_work) {}

  // RESOURCE_EXHAUSTED (naming the bound and its flag) when the request does not fit.
  absl::Status Push(std::shared_ptr<Work> work);
  bool empty() const { return queue_.empty(); }
  int size() const { return static_cast<int>(queue_.size()); }
  const Work& front() const { return *queue_.front(); }
  int rows() const;                      // sample rows of every queued request
  int64_t work() const { return work_; }  // their row-steps

  // Removes the cancelled and expired requests (they leave at once, not when their turn comes).
  std::vector<std::shared_ptr<Work>> TakeDropped(Clock::time_point now);
  // Removes requests in arrival order while `room` rows are left (each takes its rows from
  // it), at most `max_count` of them.
  std::vector<std::shared_ptr<Work>> TakeForRoom(int room, int max_count);
  std::vector<std::shared_ptr<Work>> TakeAll();
  // The earliest queued request nobody has claimed for prefetching, among those that start
  // within the first `window_rows` rows of the queue (encoding further ahead would only hold
  // memory for contexts that are not needed soon); it is claimed. nullptr if none.
  std::shared_ptr<Work> ClaimForPrefetch(int window_rows);

 private:
  const int max_requests_;
  const int64_t max_work_;
  std::deque<std::shared_ptr<Work>> queue_;
  int64_t work_ = 0;
};

}  // namespace equidiff::server
