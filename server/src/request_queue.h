// Requests accepted but not yet started, in arrival order. Not thread-safe: the scheduler
// holds its lock around every call.
#pragma once

#include <deque>
#include <memory>
#include <vector>

#include "absl/status/status.h"
#include "work.h"

namespace equidiff::server {

class RequestQueue {
 public:
  explicit RequestQueue(int max_requests) : max_requests_(max_requests) {}

  // RESOURCE_EXHAUSTED (naming the bound) when the request does not fit.
  absl::Status Push(std::shared_ptr<Work> work);
  bool empty() const { return queue_.empty(); }
  int size() const { return static_cast<int>(queue_.size()); }
  const Work& front() const { return *queue_.front(); }
  int rows() const;  // sample rows of every queued request

  // Removes the cancelled and expired requests (they leave at once, not when their turn comes).
  std::vector<std::shared_ptr<Work>> TakeDropped(Clock::time_point now);
  // Removes requests in arrival order while `room` (free batch rows) is left; each takes
  // its rows from it.
  std::vector<std::shared_ptr<Work>> TakeForRoom(int room);
  std::vector<std::shared_ptr<Work>> TakeAll();

 private:
  const int max_requests_;
  std::deque<std::shared_ptr<Work>> queue_;
};

}  // namespace equidiff::server
