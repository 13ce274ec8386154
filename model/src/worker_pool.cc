#include "equidiff/worker_pool.h"

namespace equidiff {

WorkerPool::WorkerPool(int threads) {
  for (int i = 1; i < threads; ++i) helpers_.emplace_back([this, i] { Helper(i); });
}

WorkerPool::~WorkerPool() {
  {
    std::lock_guard<std::mutex> l(mu_);
    stop_ = true;
  }
  start_cv_.notify_all();
  for (auto& t : helpers_) t.join();
}

void WorkerPool::Helper(int index) {
  unsigned seen = 0;
  while (true) {
    Fn fn;
    void* ctx;
    {
      std::unique_lock<std::mutex> l(mu_);
      start_cv_.wait(l, [&] { return stop_ || generation_ != seen; });
      if (stop_) return;
      seen = generation_;
      if (index >= parts_) continue;
      fn = fn_;
      ctx = ctx_;
    }
    fn(ctx, index);
    std::lock_guard<std::mutex> l(mu_);
    if (--pending_ == 0) done_cv_.notify_one();
  }
}

void WorkerPool::Run(int parts, Fn fn, void* ctx) {
  if (parts <= 1 || helpers_.empty()) {
    for (int p = 0; p < parts; ++p) fn(ctx, p);
    return;
  }
  {
    std::lock_guard<std::mutex> l(mu_);
    fn_ = fn;
    ctx_ = ctx;
    parts_ = parts;
    pending_ = parts - 1;
    ++generation_;
  }
  start_cv_.notify_all();
  fn(ctx, 0);
  std::unique_lock<std::mutex> l(mu_);
  done_cv_.wait(l, [&] { return pending_ == 0; });
}

}  // namespace equidiff
