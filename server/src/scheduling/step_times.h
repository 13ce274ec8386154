// How long one diffusion step takes, by batch size: admission's measure of compute. It is fed
// only compute (a step plus what the thread did between two steps while it stayed busy, never
// the time it waited for requests), and it is built so that nothing the traffic does can keep
// it wrong (docs/admission.md#the-step-time):
// - steps are kept per bucket of batch sizes (1, 2, 3-4, 5-8, ... rows), and a bucket's
//   estimate is the median of its last kWindow steps: fewer than half of them may be outliers
//   (a stalled step, a paused process) without moving it, and kWindow / 2 + 1 ordinary steps
//   undo any number of outliers;
// - each bucket keeps its floor, the lowest median it has had: what the machine has shown it
//   can do unloaded. A bucket that saw no step for kStaleAfter is judged on its floor, so an
//   estimate that refused calls cannot refresh outlives its evidence by kStaleAfter at most.
// Thread-safe: every compute thread reports to it.
#pragma once

#include <array>
#include <chrono>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"
#include "scheduling/clock.h"

namespace equidiff::server {

class StepTimes {
 public:
  static constexpr int kWindow = 16;    // steps kept per bucket
  static constexpr int kMinSteps = 3;   // steps a bucket needs before it is used
  static constexpr auto kStaleAfter = std::chrono::seconds(2);

  explicit StepTimes(const TimeSource& clock) : clock_(clock) {}

  // A step of `rows` rows that took `seconds` of compute.
  void Observe(int rows, double seconds);
  // False until some bucket has kMinSteps steps: nothing can be estimated before.
  bool known() const;
  // One step of a batch of `rows` rows (>= 1), from its bucket or, if that has too few steps,
  // from the nearest buckets that have: between a smaller and a larger batch, interpolated in
  // rows; above the largest, extrapolated along the line through the two largest (or in
  // proportion to the rows if there is one: a step costs at most that); below the smallest,
  // that one's time (a smaller batch is no slower). 0 if !known().
  double StepSeconds(int rows) const;
  // The same from the floors: one step on an unloaded machine.
  double UnloadedStepSeconds(int rows) const;

 private:
  static constexpr int kBuckets = 32;
  struct Bucket {
    std::array<double, kWindow> steps{};
    std::array<int, kWindow> rows{};
    int count = 0, next = 0;
    double median = 0, floor = 0;
    double mean_rows = 0;  // of the steps in the window
    Clock::time_point last;
  };
  static int BucketOf(int rows);
  double Estimate(int rows, bool unloaded) const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  double BucketSeconds(const Bucket& b, bool unloaded, Clock::time_point now) const;

  const TimeSource& clock_;
  mutable absl::Mutex mu_;
  std::array<Bucket, kBuckets> buckets_ ABSL_GUARDED_BY(mu_);
};

}  // namespace equidiff::server
