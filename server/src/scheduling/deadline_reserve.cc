#include "scheduling/deadline_reserve.h"

#include <algorithm>
#include <cmath>

namespace equidiff::server {

void DeadlineReserve::ObserveLead(double lead_s) {
  if (!std::isfinite(lead_s) || lead_s <= 0) return;  // cancelled after our deadline: no lead
  const Lead lead{lead_s, clock_.Now()};
  absl::MutexLock l(&mu_);
  if (leads_.size() < static_cast<size_t>(kWindow)) leads_.push_back(lead);
  else leads_[next_] = lead;
  next_ = (next_ + 1) % kWindow;
}

double DeadlineReserve::largest_lead_s() const {
  const auto oldest = clock_.Now() - kMaxAge;
  absl::MutexLock l(&mu_);
  double largest = 0;
  for (const Lead& lead : leads_)
    if (lead.at >= oldest) largest = std::max(largest, lead.seconds);
  return largest;
}

double DeadlineReserve::SecondsFor(double timeout_s) const {
  if (!(timeout_s > 0)) return 0;
  return std::min(kMaxFraction * timeout_s, kTimeoutFraction * timeout_s + largest_lead_s());
}

}  // namespace equidiff::server
