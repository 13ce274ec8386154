// How much admission enlarges its time estimates (docs/admission.md#the-margin), from how wrong
// they were: for every call that was admitted with an estimate, the ratio of the time it took
// (acceptance to finish, or to a projected finish for one refused when it left the queue) to the
// estimate. The margin is a high quantile of the recent ratios, never below the 1.25 that served
// on a quiet machine (a lower one was measured to cost expiries and gain no goodput), and higher
// on a shared host where estimates run late. Thread-safe.
#pragma once

#include <atomic>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"

namespace equidiff::server {

class EstimateMargin {
 public:
  static constexpr double kInitial = 1.25;    // until kMinObservations ratios are in
  static constexpr int kMinObservations = 32;
  static constexpr int kWindow = 256;         // most recent ratios kept
  static constexpr double kQuantile = 0.95;
  static constexpr double kMin = kInitial, kMax = 2.0;

  // fixed > 0: always that margin (--admission_margin); 0: measured.
  explicit EstimateMargin(double fixed = 0) : fixed_(fixed), margin_(fixed > 0 ? fixed : kInitial) {}
  // A call estimated at `estimated_s` took `actual_s` (both from its acceptance).
  void Observe(double actual_s, double estimated_s);
  double margin() const { return margin_.load(std::memory_order_relaxed); }

 private:
  const double fixed_;
  std::atomic<double> margin_;
  absl::Mutex mu_;
  std::vector<double> ratios_ ABSL_GUARDED_BY(mu_);  // ring of the last kWindow
  size_t next_ ABSL_GUARDED_BY(mu_) = 0;
};

}  // namespace equidiff::server
