// How much of a call's time admission keeps back for its reply to reach the client. The client's
// own timer fires at its deadline, which comes before ours: our deadline is the timeout gRPC
// received plus the moment the request arrived, so it runs late by the request's transit, and
// the reply still has to travel back after our last step. Without a reserve, calls that
// finished just inside our deadline expired at the client (21 in a 20 s DDIM-20 overload run,
// all within 3.5 ms after the 500 ms deadline; docs/admission.md#the-reply-reserve).
//
// The reserve is 1 % of the call's timeout plus the largest lead seen in the last kMaxAge: when
// gRPC cancels a call because the client's deadline passed, our deadline minus that moment is
// how far ahead the client's deadline ran. It is at most a tenth of the timeout (the slack with
// which such a cancel counts as the deadline), and a lead is forgotten after kMaxAge, so a
// burst of slow arrivals cannot hold calls back for long. Thread-safe.
#pragma once

#include <chrono>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"
#include "scheduling/clock.h"

namespace equidiff::server {

class DeadlineReserve {
 public:
  static constexpr double kTimeoutFraction = 0.01;  // always kept back
  static constexpr double kMaxFraction = 0.1;       // never more than this of the timeout
  static constexpr auto kMaxAge = std::chrono::seconds(60);
  static constexpr int kWindow = 64;  // most recent leads kept

  explicit DeadlineReserve(const TimeSource& clock) : clock_(clock) {}
  // gRPC cancelled a call at the client's deadline `lead_s` before ours.
  void ObserveLead(double lead_s);
  // Seconds to keep back from a call whose timeout (deadline less acceptance) is `timeout_s`.
  double SecondsFor(double timeout_s) const;
  double largest_lead_s() const;  // of the last kMaxAge; 0 if none

 private:
  struct Lead {
    double seconds;
    Clock::time_point at;
  };
  const TimeSource& clock_;
  mutable absl::Mutex mu_;
  std::vector<Lead> leads_ ABSL_GUARDED_BY(mu_);  // ring of the last kWindow
  size_t next_ ABSL_GUARDED_BY(mu_) = 0;
};

}  // namespace equidiff::server
