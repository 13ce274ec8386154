// The measured speed of the diffusion steps, for admission's deadline estimates: a moving
// average of one step's duration and of the row-steps per second one compute thread does.
// Thread-safe (every compute thread reports to it).
#pragma once

#include <algorithm>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"

namespace equidiff::server {

class StepRate {
 public:
  explicit StepRate(int threads) : steps_until_free_(std::max(1, threads), 0) {}
  // A step of `rows` rows that took `seconds`.
  void Observe(int rows, double seconds);
  // False until enough steps were seen to estimate anything.
  bool known() const;
  double step_seconds() const;          // one step of a typical batch
  double row_steps_per_second() const;  // per compute thread
  // Compute thread `thread` is full and its first rows finish in `steps` steps (0: it has room).
  void SetStepsUntilFree(int thread, int steps);
  // The soonest any compute thread has a free row, in seconds.
  double seconds_until_free() const;

 private:
  static constexpr int kWarmup = 5;       // steps before the estimates are used
  static constexpr double kWeight = 0.05;  // of each new step in the moving averages
  mutable absl::Mutex mu_;
  int steps_ ABSL_GUARDED_BY(mu_) = 0;
  double step_seconds_ ABSL_GUARDED_BY(mu_) = 0;
  double rate_ ABSL_GUARDED_BY(mu_) = 0;
  std::vector<int> steps_until_free_ ABSL_GUARDED_BY(mu_);
};

}  // namespace equidiff::server
