// A fixed set of helper threads that run one function over a range of part indices and wait
// for all of them: how a diffusion step's rows are split across cores. Parts are independent
// (each row's result depends only on its own inputs), so splitting never changes a result.
// Run() neither allocates nor creates threads, so it can sit inside the diffusion loop.
//
// A diffusion calls Run() once per step, a few hundred microseconds apart. Waking a thread
// blocked on a condition variable costs tens of microseconds on a VM, a large part of a
// 20-row step, so both sides spin briefly (kSpinNanos) before they block: helpers catch the
// next step while they spin, and an idle pool still sleeps instead of burning a core.
#pragma once

#include <atomic>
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

  // How long a waiting side spins before it blocks.
  static constexpr long kSpinNanos = 200'000;

 private:
  void Helper(int index);
  unsigned WaitForWork(unsigned seen);  // the new generation, or seen when stopping
  void WaitUntilDone();

  std::vector<std::thread> helpers_;
  std::mutex mu_;
  std::condition_variable start_cv_, done_cv_;
  // Written by Run() before generation_ is advanced (release), read after it is seen (acquire).
  Fn fn_ = nullptr;
  void* ctx_ = nullptr;
  int parts_ = 0;
  std::atomic<int> pending_{0};
  std::atomic<unsigned> generation_{0};
  std::atomic<bool> stop_{false};
};

}  // namespace equidiff
