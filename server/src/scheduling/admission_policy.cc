#include "scheduling/admission_policy.h"

#include <algorithm>
#include <limits>

#include "absl/strings/str_format.h"

namespace equidiff::server {
namespace {

double Seconds(Clock::duration d) { return std::chrono::duration<double>(d).count(); }

}  // namespace

int StepsUntilRowsFree(absl::Span<const int> rows_end_in, int beyond_room, int own_rows, int iterations) {
  if (beyond_room <= 0) return 0;
  std::vector<int> ends(rows_end_in.begin(), rows_end_in.end());
  ends.insert(std::upper_bound(ends.begin(), ends.end(), iterations), std::max(0, own_rows), iterations);
  if (ends.empty()) return 0;
  const int n = static_cast<int>(ends.size());
  if (beyond_room <= n) return ends[beyond_room - 1];
  return ends.back() * ((beyond_room + n - 1) / n);  // more than one turnover of the batch
}

AdmissionPolicy::AdmissionPolicy(AdmissionOptions options, const TimeSource& clock)
    : options_(options),
      clock_(clock),
      steps_(clock),
      margin_(clock, options.fixed_margin),
      reserve_(clock),
      threads_(std::max(1, options.compute_threads)) {}

void AdmissionPolicy::ReportThread(int thread, int rows, std::vector<int> rows_end_in) {
  absl::MutexLock l(&mu_);
  threads_[thread] = {rows, std::move(rows_end_in)};
}

int AdmissionPolicy::StepsUntilFree(const ThreadState& t) const {
  const bool full = static_cast<int>(t.rows_end_in.size()) >= std::max(1, options_.max_batch_rows);
  return full ? t.rows_end_in.front() : 0;
}

// Idle: nothing queued ahead and no compute thread running a row.
bool AdmissionPolicy::Idle(const AdmissionPoint& at) const {
  if (at.queued_row_steps > 0 || at.starting_beside_rows.value_or(0) > 0) return false;
  absl::MutexLock l(&mu_);
  return std::all_of(threads_.begin(), threads_.end(), [](const ThreadState& t) { return t.rows == 0; });
}

// Until the soonest compute thread has a free row: 0 if one has room now.
double AdmissionPolicy::WaitForRowSeconds() const {
  absl::MutexLock l(&mu_);
  double wait_s = std::numeric_limits<double>::infinity();
  for (const ThreadState& t : threads_)
    wait_s = std::min(wait_s, StepsUntilFree(t) * steps_.StepSeconds(std::clamp(t.rows, 1, options_.max_batch_rows)));
  return wait_s;
}

std::optional<CompletionEstimate> AdmissionPolicy::Estimate(int rows, int iterations, const AdmissionPoint& at) const {
  if (!steps_.known()) return std::nullopt;
  const int capacity = std::max(1, options_.max_batch_rows);
  CompletionEstimate e;
  e.iterations = iterations;
  e.waves = std::max(1, (rows + capacity - 1) / capacity);
  const int wave_rows = std::clamp(rows, 1, capacity);
  e.idle = Idle(at);
  if (e.idle) {
    e.batch_rows = wave_rows;
    e.step_s = steps_.UnloadedStepSeconds(e.batch_rows);
    return e;
  }
  if (at.starting_beside_rows) {
    e.batch_rows = std::min(capacity, *at.starting_beside_rows + wave_rows);
    const int committed = *at.starting_beside_rows;
    e.wait_s = StepsUntilRowsFree(at.rows_end_in, committed + wave_rows - capacity, capacity - committed, iterations) *
               steps_.StepSeconds(capacity);
  } else {
    e.wait_s = WaitForRowSeconds();
    const double full_batch_s = steps_.StepSeconds(capacity);
    const double row_steps_per_s = std::max(1, options_.compute_threads) * capacity / full_batch_s;
    e.queue_s = static_cast<double>(at.queued_row_steps) / row_steps_per_s;
    // A call that waits for rows steps in a full batch; one that starts at once joins the
    // least loaded thread's batch.
    int least_rows = capacity;
    int overflow_steps = 0;  // until its rows beyond that batch's room can start
    {
      absl::MutexLock l(&mu_);
      const ThreadState* least = nullptr;
      for (const ThreadState& t : threads_)
        if (StepsUntilFree(t) == 0 && (!least || t.rows < least->rows)) least = &t;
      if (least) {
        least_rows = std::min(least->rows, capacity);
        overflow_steps = StepsUntilRowsFree(least->rows_end_in, least->rows + wave_rows - capacity,
                                            capacity - least->rows, iterations);
      }
    }
    const bool waits = at.queued_row_steps > 0 || e.wait_s > 0;
    e.batch_rows = waits ? capacity : std::min(capacity, least_rows + wave_rows);
    if (!waits) e.wait_s = overflow_steps * steps_.StepSeconds(capacity);
  }
  e.step_s = steps_.StepSeconds(e.batch_rows);
  return e;
}

absl::Status AdmissionPolicy::Judge(Work& w, const AdmissionPoint& at) const {
  const auto e = Estimate(w.total_rows(), w.schedule.iterations(), at);
  if (!e) return absl::OkStatus();  // nothing measured yet: every call runs, and teaches
  const bool arrival = !at.starting_beside_rows;
  if (arrival) w.estimate_s = e->total_s();
  if (!options_.reject_late || !w.deadline) return absl::OkStatus();
  const auto now = clock_.Now();
  const double margin = e->idle ? 1.0 : margin_.margin();
  // The time left, less what the reply needs to reach the client before the client's deadline.
  const double reserve_s = reserve_.SecondsFor(Seconds(*w.deadline - w.accepted));
  const double left_s = Seconds(*w.deadline - now) - reserve_s;
  if (e->total_s() * margin <= left_s) return absl::OkStatus();
  const std::string terms = absl::StrFormat(
      "%d x %d iterations at %.2f ms/step of %d rows%s", e->waves, e->iterations, e->step_s * 1e3, e->batch_rows,
      e->idle ? ", unloaded" : "");
  if (arrival)
    return absl::DeadlineExceededError(absl::StrFormat(
        "cannot finish before the deadline: estimated %.0f ms (%.0f ms until a batch row frees, %d queued row-steps "
        "ahead taking %.0f ms, then %s) x %.2f margin, deadline in %.0f ms (%.1f ms of it kept for the reply)",
        e->total_s() * 1e3, e->wait_s * 1e3, at.queued_row_steps, e->queue_s * 1e3, terms, margin,
        (left_s + reserve_s) * 1e3, reserve_s * 1e3));
  w.projected_s = Seconds(now - w.accepted) + e->total_s();
  return absl::DeadlineExceededError(absl::StrFormat(
      "cannot finish before the deadline: its %s need an estimated %.0f ms x %.2f margin, %.0f ms left (less %.1f ms "
      "kept for the reply) after %.0f ms queued; not started",
      terms, e->total_s() * 1e3, margin, (left_s + reserve_s) * 1e3, reserve_s * 1e3, Seconds(now - w.accepted) * 1e3));
}

}  // namespace equidiff::server
