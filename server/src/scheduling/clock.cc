#include "scheduling/clock.h"

namespace equidiff::server {
namespace {

class SteadyTimeSource final : public TimeSource {
 public:
  Clock::time_point Now() const override { return Clock::now(); }
  void WaitUntil(absl::CondVar& cv, absl::Mutex& mu, Clock::time_point until,
                 const std::function<bool()>& ready) const override {
    while (!ready()) {
      const auto now = Clock::now();
      if (now >= until) return;
      cv.WaitWithTimeout(&mu, absl::FromChrono(until - now));
    }
  }
};

}  // namespace

const TimeSource& SteadyTime() {
  static const SteadyTimeSource steady;
  return steady;
}

void ManualClock::WaitUntil(absl::CondVar& cv, absl::Mutex& mu, Clock::time_point until,
                            const std::function<bool()>& ready) const {
  while (!ready() && Now() < until) cv.WaitWithTimeout(&mu, absl::Milliseconds(1));
}

}  // namespace equidiff::server
