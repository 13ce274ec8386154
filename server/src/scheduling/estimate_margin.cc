#include "scheduling/estimate_margin.h"

#include <algorithm>
#include <cmath>

namespace equidiff::server {

void EstimateMargin::Observe(double actual_s, double estimated_s) {
  if (fixed_ > 0 || !(estimated_s > 0) || !std::isfinite(actual_s) || actual_s < 0) return;
  const Ratio r{actual_s / estimated_s, clock_.Now()};
  absl::MutexLock l(&mu_);
  if (ratios_.size() < static_cast<size_t>(kWindow)) ratios_.push_back(r);
  else ratios_[next_] = r;
  next_ = (next_ + 1) % kWindow;
}

double EstimateMargin::margin() const {
  if (fixed_ > 0) return fixed_;
  const auto oldest = clock_.Now() - kMaxAge;
  std::vector<double> fresh;
  {
    absl::MutexLock l(&mu_);
    fresh.reserve(ratios_.size());
    for (const Ratio& r : ratios_)
      if (r.at >= oldest) fresh.push_back(r.value);
  }
  if (fresh.size() < static_cast<size_t>(kMinObservations)) return kInitial;
  const size_t at = static_cast<size_t>(std::ceil(kQuantile * fresh.size())) - 1;
  std::nth_element(fresh.begin(), fresh.begin() + at, fresh.end());
  return std::clamp(fresh[at], kMin, kMax);
}

}  // namespace equidiff::server
