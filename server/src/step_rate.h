// The measured speed of the diffusion steps, for admission's deadline estimates: a moving
// average of one step's duration and of the row-steps per second one compute thread does.
// Thread-safe (every compute thread reports to it).
#pragma once

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"

namespace equidiff::server {

class StepRate {
 public:
  // A step of `rows` rows that took `seconds`.
  void Observe(int rows, double seconds);
  // False until enough steps were seen to estimate anything.
  bool known() const;
  double step_seconds() const;          // one step of a typical batch
  double row_steps_per_second() const;  // per compute thread

 private:
  static constexpr int kWarmup = 5;       // steps before the estimates are used
  static constexpr double kWeight = 0.05;  // of each new step in the moving averages
  mutable absl::Mutex mu_;
  int steps_ ABSL_GUARDED_BY(mu_) = 0;
  double step_seconds_ ABSL_GUARDED_BY(mu_) = 0;
  double rate_ ABSL_GUARDED_BY(mu_) = 0;
};

}  // namespace equidiff::server
