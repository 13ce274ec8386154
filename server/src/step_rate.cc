#include "step_rate.h"

namespace equidiff::server {

void StepRate::Observe(int rows, double seconds) {
  if (rows <= 0 || seconds <= 0) return;
  absl::MutexLock l(&mu_);
  const double w = steps_ == 0 ? 1.0 : kWeight;
  step_seconds_ += w * (seconds - step_seconds_);
  rate_ += w * (rows / seconds - rate_);
  ++steps_;
}

bool StepRate::known() const {
  absl::MutexLock l(&mu_);
  return steps_ >= kWarmup;
}

double StepRate::step_seconds() const {
  absl::MutexLock l(&mu_);
  return step_seconds_;
}

double StepRate::row_steps_per_second() const {
  absl::MutexLock l(&mu_);
  return rate_;
}

void StepRate::SetStepsUntilFree(int thread, int steps) {
  absl::MutexLock l(&mu_);
  steps_until_free_[thread] = steps;
}

double StepRate::seconds_until_free() const {
  absl::MutexLock l(&mu_);
  return *std::min_element(steps_until_free_.begin(), steps_until_free_.end()) * step_seconds_;
}

}  // namespace equidiff::server
