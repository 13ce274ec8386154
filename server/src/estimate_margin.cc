#include "estimate_margin.h"

#include <algorithm>
#include <cmath>

namespace equidiff::server {

void EstimateMargin::Observe(double actual_s, double estimated_s) {
  if (fixed_ > 0 || !(estimated_s > 0) || !std::isfinite(actual_s) || actual_s < 0) return;
  absl::MutexLock l(&mu_);
  const double ratio = actual_s / estimated_s;
  if (ratios_.size() < static_cast<size_t>(kWindow)) ratios_.push_back(ratio);
  else ratios_[next_] = ratio;
  next_ = (next_ + 1) % kWindow;
  if (ratios_.size() < static_cast<size_t>(kMinObservations)) return;
  std::vector<double> sorted = ratios_;
  const size_t at = static_cast<size_t>(std::ceil(kQuantile * sorted.size())) - 1;
  std::nth_element(sorted.begin(), sorted.begin() + at, sorted.end());
  margin_.store(std::clamp(sorted[at], kMin, kMax), std::memory_order_relaxed);
}

}  // namespace equidiff::server
