// A fixed set of helper threads that run one function over a range of part indices and wait
// for all of them: how a diffusion step's rows are split across cores. Parts are independent
// (each row's result depends only on its own inputs), so splitting never changes a result.
// Run() neither allocates nor creates threads, so it can sit inside the diffusion loop.
#pragma once

#include <condition_variable>
#include <mutex>
#include <thread>
#include <vector>

namespace equidiff {

class WorkerPool {
 public:
  using Fn = void (*)(void* ctx, int part);
  explicit WorkerPool(int threads);  // threads - 1 helpers; the caller's thread does part 0
  ~WorkerPool();
  WorkerPool(const WorkerPool&) = delete;
  WorkerPool& operator=(const WorkerPool&) = delete;

  int threads() const { return static_cast<int>(helpers_.size()) + 1; }
  // Runs fn(ctx, p) for p in [0, parts), parts <= threads(), and returns when all are done.
  void Run(int parts, Fn fn, void* ctx);

 private:
  void Helper(int index);
  std::vector<std::thread> helpers_;
  std::mutex mu_;
  std::condition_variable start_cv_, done_cv_;
  Fn fn_ = nullptr;
  void* ctx_ = nullptr;
  int parts_ = 0, pending_ = 0;
  unsigned generation_ = 0;
  bool stop_ = false;
};

}  // namespace equidiff
