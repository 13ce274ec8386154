// How much admission enlarges its time estimates (docs/admission.md#the-margin), from how wrong
// they were: for every call that was admitted with an estimate, the ratio of the time it took
// (acceptance to finish, or to a projected finish for one refused when it left the queue) to the
// estimate. The margin is a high quantile of the ratios of the last kMaxAge, never below the
// 1.25 that served on a quiet machine (a lower one was measured to cost expiries and gain no
// goodput), and higher on a shared host where estimates run late. Ratios older than kMaxAge
// are forgotten, so calls slowed by a pause or a stall move it for kMaxAge at most, whatever
// follows. Thread-safe. margin() is asked at every admission: it keeps its answer until a
// ratio is observed or the oldest fresh one ages out, the only two events that change it.
#pragma once

#include <chrono>
#include <optional>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"
#include "scheduling/clock.h"

namespace equidiff::server {

class EstimateMargin {
 public:
  static constexpr double kInitial = 1.25;    // while fewer than kMinObservations ratios are fresh
  static constexpr int kMinObservations = 32;
  static constexpr int kWindow = 256;         // most recent ratios kept
  static constexpr double kQuantile = 0.95;
  static constexpr double kMin = kInitial, kMax = 2.0;
  static constexpr auto kMaxAge = std::chrono::seconds(60);

  // fixed > 0: always that margin (--admission_margin); 0: measured.
  explicit EstimateMargin(const TimeSource& clock, double fixed = 0) : clock_(clock), fixed_(fixed) {}
  // A call estimated at `estimated_s` took `actual_s` (both from its acceptance).
  void Observe(double actual_s, double estimated_s);
  double margin() const;

 private:
  struct Ratio {
    double value;
    Clock::time_point at;
  };
  const TimeSource& clock_;
  const double fixed_;
  mutable absl::Mutex mu_;
  std::vector<Ratio> ratios_ ABSL_GUARDED_BY(mu_);  // ring of the last kWindow
  size_t next_ ABSL_GUARDED_BY(mu_) = 0;
  struct Cached {
    double margin;
    Clock::time_point valid_until;  // when the oldest ratio it counted ages out
  };
  mutable std::optional<Cached> cached_ ABSL_GUARDED_BY(mu_);
  mutable std::vector<double> fresh_ ABSL_GUARDED_BY(mu_);  // scratch, so margin() does not allocate
};

}  // namespace equidiff::server
