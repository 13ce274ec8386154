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
  cached_.reset();
}

double EstimateMargin::margin() const {
  if (fixed_ > 0) return fixed_;
  const auto now = clock_.Now();
  absl::MutexLock l(&mu_);
  if (cached_ && now < cached_->valid_until) return cached_->margin;
  const auto oldest = now - kMaxAge;
  fresh_.clear();
  Clock::time_point first_expiry = Clock::time_point::max();
  for (const Ratio& r : ratios_)
    if (r.at >= oldest) {
      fresh_.push_back(r.value);
      first_expiry = std::min(first_expiry, r.at + kMaxAge);
    }
  double margin = kInitial;
  if (fresh_.size() >= static_cast<size_t>(kMinObservations)) {
    const size_t at = static_cast<size_t>(std::ceil(kQuantile * fresh_.size())) - 1;
    std::nth_element(fresh_.begin(), fresh_.begin() + at, fresh_.end());
    margin = std::clamp(fresh_[at], kMin, kMax);
  }
  cached_ = Cached{margin, first_expiry};
  return margin;
}

}  // namespace equidiff::server
