#include "equidiff/worker_pool.h"

#include <chrono>

namespace equidiff {
namespace {

inline void CpuRelax() {
#if defined(__x86_64__) || defined(__i386__)
  __builtin_ia32_pause();
#endif
}

// Spins until done() or kSpinNanos have passed; true if done() became true.
template <typename Done>
bool SpinFor(Done done) {
  const auto until = std::chrono::steady_clock::now() + std::chrono::nanoseconds(WorkerPool::kSpinNanos);
  for (int i = 0;; ++i) {
    if (done()) return true;
    CpuRelax();
    // Reading the clock costs more than a pause; look at it every 64 spins.
    if ((i & 63) == 63 && std::chrono::steady_clock::now() >= until) return done();
  }
}

}  // namespace

WorkerPool::WorkerPool(int threads) {
  for (int i = 1; i < threads; ++i) helpers_.emplace_back([this, i] { Helper(i); });
}

WorkerPool::~WorkerPool() {
  {
    std::lock_guard<std::mutex> l(mu_);
    stop_.store(true);
  }
  start_cv_.notify_all();
  for (auto& t : helpers_) t.join();
}

unsigned WorkerPool::WaitForWork(unsigned seen) {
  auto changed = [&] { return stop_.load(std::memory_order_acquire) || generation_.load(std::memory_order_acquire) != seen; };
  if (!SpinFor(changed)) {
    std::unique_lock<std::mutex> l(mu_);
    start_cv_.wait(l, changed);
  }
  return stop_.load() ? seen : generation_.load(std::memory_order_acquire);
}

void WorkerPool::Helper(int index) {
  unsigned seen = 0;
  while (true) {
    const unsigned now = WaitForWork(seen);
    if (now == seen) return;  // stopping
    seen = now;
    if (index < parts_) fn_(ctx_, index);
    // Every helper reports, working or not, so none can still be reading this generation's
    // parts_ when Run() returns and the next Run() overwrites it.
    if (pending_.fetch_sub(1, std::memory_order_acq_rel) == 1) {
      // Under the lock, so a Run() that checked pending_ and is about to block cannot miss it.
      std::lock_guard<std::mutex> l(mu_);
      done_cv_.notify_one();
    }
  }
}

void WorkerPool::WaitUntilDone() {
  auto done = [&] { return pending_.load(std::memory_order_acquire) == 0; };
  if (SpinFor(done)) return;
  std::unique_lock<std::mutex> l(mu_);
  done_cv_.wait(l, done);
}

void WorkerPool::Run(int parts, Fn fn, void* ctx) {
  if (parts <= 1 || helpers_.empty()) {
    for (int p = 0; p < parts; ++p) fn(ctx, p);
    return;
  }
  fn_ = fn;
  ctx_ = ctx;
  parts_ = parts;
  pending_.store(static_cast<int>(helpers_.size()), std::memory_order_relaxed);
  {
    // Advanced under the lock so that a helper between its check and its wait cannot miss it.
    std::lock_guard<std::mutex> l(mu_);
    generation_.fetch_add(1, std::memory_order_release);
  }
  start_cv_.notify_all();
  fn(ctx, 0);
  WaitUntilDone();
}

}  // namespace equidiff
