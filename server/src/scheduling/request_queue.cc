#include "scheduling/request_queue.h"

#include "absl/strings/str_cat.h"

namespace equidiff::server {

absl::Status RequestQueue::Push(std::shared_ptr<Work> work) {
  if (size() >= max_requests_)
    return absl::ResourceExhaustedError(
        absl::StrCat("queue full: ", size(), " requests waiting (--max_queue_size=", max_requests_, ")"));
  const int64_t cost = work->row_steps();
  if (work_ + cost > max_work_)
    return absl::ResourceExhaustedError(absl::StrCat("queue full: ", work_, " row-steps waiting and this request needs ",
                                                     cost, " (--max_queue_work=", max_work_, ")"));
  work_ += cost;
  queue_.push_back(std::move(work));
  return absl::OkStatus();
}

int RequestQueue::rows() const {
  int n = 0;
  for (const auto& w : queue_) n += w->total_rows();
  return n;
}

std::vector<std::shared_ptr<Work>> RequestQueue::TakeDropped(Clock::time_point now) {
  std::vector<std::shared_ptr<Work>> out;
  for (auto it = queue_.begin(); it != queue_.end();) {
    if ((*it)->cancelled || Expired(**it, now)) {
      work_ -= (*it)->row_steps();
      out.push_back(std::move(*it));
      it = queue_.erase(it);
    } else {
      ++it;
    }
  }
  return out;
}

std::vector<std::shared_ptr<Work>> RequestQueue::TakeForRoom(int room, int max_count) {
  std::vector<std::shared_ptr<Work>> out;
  while (!queue_.empty() && room > 0 && static_cast<int>(out.size()) < max_count) {
    room -= queue_.front()->total_rows();
    work_ -= queue_.front()->row_steps();
    out.push_back(std::move(queue_.front()));
    queue_.pop_front();
  }
  return out;
}

std::shared_ptr<Work> RequestQueue::ClaimForPrefetch(int window_rows) {
  int rows = 0;
  for (const auto& w : queue_) {
    if (rows >= window_rows) break;
    rows += w->total_rows();
    if (!w->cancelled && !w->prefetch_claimed.exchange(true)) return w;
  }
  return nullptr;
}

std::vector<std::shared_ptr<Work>> RequestQueue::TakeAll() {
  std::vector<std::shared_ptr<Work>> out(std::make_move_iterator(queue_.begin()), std::make_move_iterator(queue_.end()));
  queue_.clear();
  work_ = 0;
  return out;
}

}  // namespace equidiff::server
