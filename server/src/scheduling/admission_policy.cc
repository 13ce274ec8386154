#include "scheduling/admission_policy.h"

#include <algorithm>
#include <functional>
#include <numeric>

#include "absl/strings/str_format.h"

namespace equidiff::server {
namespace {

double Seconds(Clock::duration d) { return std::chrono::duration<double>(d).count(); }

int WantedRows(const std::vector<StartedCall>& calls) {
  int rows = 0;
  for (const StartedCall& c : calls) rows += static_cast<int>(c.running_left.size()) + c.rows_waiting;
  return rows;
}

}  // namespace

AdmissionPolicy::AdmissionPolicy(AdmissionOptions options, const TimeSource& clock)
    : options_(options),
      clock_(clock),
      steps_(clock),
      margin_(clock, options.fixed_margin),
      threads_(std::max(1, options.compute_threads)) {}

void AdmissionPolicy::ReportThread(int thread, std::vector<StartedCall> started) {
  absl::MutexLock l(&mu_);
  threads_[thread] = std::move(started);
}

AdmissionPolicy::Placement AdmissionPolicy::Place(absl::Span<const StartedCall> queued) const {
  absl::MutexLock l(&mu_);
  const size_t n = threads_.size();
  std::vector<size_t> order(n);
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(),
                   [&](size_t a, size_t b) { return WantedRows(threads_[a]) < WantedRows(threads_[b]); });
  Placement p;
  p.idle = queued.empty() &&
           std::all_of(threads_.begin(), threads_.end(), [](const std::vector<StartedCall>& t) { return t.empty(); });
  const size_t turn = queued.size() % n;
  p.started = threads_[order[turn]];
  for (size_t i = turn; i < queued.size(); i += n) p.queued_ahead.push_back(queued[i]);
  return p;
}

CompletionEstimate AdmissionPolicy::Project(absl::Span<const StartedCall> started,
                                            absl::Span<const StartedCall> queued_ahead, int rows, int iterations,
                                            bool idle) const {
  const int capacity = std::max(1, options_.max_batch_rows);
  const std::function<double(int)> step_s = [this, idle](int n) {
    return idle ? steps_.UnloadedStepSeconds(n) : steps_.StepSeconds(n);
  };
  std::vector<StartedCall> queued(queued_ahead.begin(), queued_ahead.end());
  queued.push_back({{}, rows, iterations, std::nullopt});
  auto starting_after = [&](int hold_steps) { return ProjectBatch(started, queued, capacity, step_s, hold_steps); };
  Projection projected = starting_after(0);
  CompletionEstimate e;
  e.iterations = iterations;
  e.queued_ahead = static_cast<int>(queued_ahead.size());
  e.idle = idle;
  // The admitted calls it could make late: on time without it on the bare projection (a call
  // admitted on an idle server had no margin), later with it, and then late by the margin's
  // measure.
  const size_t admitted = started.size() + queued_ahead.size();
  auto deadline_of = [&](size_t i) {
    return i < started.size() ? started[i].deadline : queued_ahead[i - started.size()].deadline;
  };
  std::vector<size_t> protected_calls;
  const Projection without = ProjectBatch(started, queued_ahead, capacity, step_s);
  const auto now = clock_.Now();
  for (size_t i = 0; i < admitted; ++i)
    if (auto d = deadline_of(i); d && without.finish_s[i] <= Seconds(*d - now)) protected_calls.push_back(i);
  const double margin = margin_.margin();
  auto makes_late = [&](const Projection& with) {
    return std::any_of(protected_calls.begin(), protected_calls.end(), [&](size_t i) {
      return with.finish_s[i] > without.finish_s[i] * (1 + 1e-9) &&
             with.finish_s[i] * margin > Seconds(*deadline_of(i) - now);
    });
  };
  if (makes_late(projected)) {
    // Held back for the fewest steps that make nobody late; once the batch has run empty, nobody is.
    int late = 0, in_time = without.steps + 1;
    while (in_time - late > 1) {
      const int mid = (late + in_time) / 2;
      (makes_late(starting_after(mid)) ? late : in_time) = mid;
    }
    projected = starting_after(in_time);
    e.held = true;
  }
  e.start_s = projected.last_start_s;
  e.finish_s = projected.finish_s.back();
  return e;
}

std::optional<CompletionEstimate> AdmissionPolicy::Estimate(int rows, int iterations, const AdmissionPoint& at) const {
  if (!steps_.known()) return std::nullopt;
  if (!at.at_start) {
    const Placement p = Place(at.queued);
    return Project(p.started, p.queued_ahead, rows, iterations, p.idle);
  }
  bool idle = at.started.empty();
  if (idle) {
    absl::MutexLock l(&mu_);
    idle = std::all_of(threads_.begin(), threads_.end(), [](const std::vector<StartedCall>& t) { return t.empty(); });
  }
  return Project(at.started, {}, rows, iterations, idle);
}

absl::Status AdmissionPolicy::Judge(Work& w, const AdmissionPoint& at, bool* must_wait) const {
  if (must_wait) *must_wait = false;
  const auto e = Estimate(w.total_rows(), w.schedule.iterations(), at);
  if (!e) return absl::OkStatus();  // nothing measured yet: every call runs, and teaches
  if (must_wait) *must_wait = e->held;
  if (!at.at_start) w.estimate_s = e->total_s();
  if (!options_.reject_late || !w.deadline) return absl::OkStatus();
  const auto now = clock_.Now();
  const double margin = e->idle ? 1.0 : margin_.margin();
  const double left_s = Seconds(*w.deadline - now);
  if (e->total_s() * margin <= left_s) return absl::OkStatus();
  const std::string terms = absl::StrFormat(
      "starts in %.0f ms%s%s, then %d iterations; projected on its compute thread's batch%s", e->start_s * 1e3,
      e->queued_ahead > 0 ? absl::StrFormat(" behind %d queued calls", e->queued_ahead) : "",
      e->held ? ", held back so as not to make an admitted call late" : "", e->iterations,
      e->idle ? ", unloaded" : "");
  if (!at.at_start)
    return absl::DeadlineExceededError(
        absl::StrFormat("cannot finish before the deadline: estimated %.0f ms (%s) x %.2f margin, deadline in %.0f ms",
                        e->total_s() * 1e3, terms, margin, left_s * 1e3));
  w.projected_s = Seconds(now - w.accepted) + e->total_s();
  return absl::DeadlineExceededError(absl::StrFormat(
      "cannot finish before the deadline: estimated %.0f ms (%s) x %.2f margin, %.0f ms left after %.0f ms queued; "
      "not started",
      e->total_s() * 1e3, terms, margin, left_s * 1e3, Seconds(now - w.accepted) * 1e3));
}

}  // namespace equidiff::server
