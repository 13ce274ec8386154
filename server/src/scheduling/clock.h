// The scheduler's time source. Production uses the steady clock; tests use ManualClock, so
// deadline, queue-delay and admission tests move time forward instead of sleeping. Every time
// point in the server (deadlines, acceptance times) is on the scale of the clock in use.
#pragma once

#include <atomic>
#include <chrono>
#include <functional>

#include "absl/synchronization/mutex.h"

namespace equidiff::server {

using Clock = std::chrono::steady_clock;

class TimeSource {
 public:
  virtual ~TimeSource() = default;
  virtual Clock::time_point Now() const = 0;
  // With `mu` held: waits on `cv` until `ready()` holds or Now() reaches `until`.
  virtual void WaitUntil(absl::CondVar& cv, absl::Mutex& mu, Clock::time_point until,
                         const std::function<bool()>& ready) const = 0;
};

// The process-wide steady clock.
const TimeSource& SteadyTime();

// Time that moves only when a test calls Advance(). Waiters poll it every millisecond of real
// time, so an Advance() wakes them without the clock knowing who waits.
class ManualClock final : public TimeSource {
 public:
  Clock::time_point Now() const override { return Clock::time_point(Clock::duration(ticks_.load())); }
  void Advance(Clock::duration d) { ticks_ += d.count(); }
  void WaitUntil(absl::CondVar& cv, absl::Mutex& mu, Clock::time_point until,
                 const std::function<bool()>& ready) const override;

 private:
  std::atomic<Clock::rep> ticks_{std::chrono::duration_cast<Clock::duration>(std::chrono::hours(1)).count()};
};

}  // namespace equidiff::server
