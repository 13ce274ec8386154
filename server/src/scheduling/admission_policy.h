// Admission: whether a call can finish before its deadline, decided in one place, at arrival
// (Scheduler::Submit) and again when a compute thread starts it (BatchRunner::Start). It owns the
// estimates it uses: the step times by batch size (step_times.h), the margin learnt from how late
// calls ran (estimate_margin.h), and what each compute thread runs (its started calls, reported
// at every step). A call is projected on the batch of the compute thread it would run on, with
// that thread's started calls and its share of the queue ahead (batch_projection.h), which gives
// the one estimate used at arrival and at start. docs/admission.md states it and what the policy
// promises:
// - its estimates measure compute only: idle time never enters, and pauses and outlier steps
//   move them for a bounded number of steps or seconds;
// - it cannot lock itself out: on an idle server a call is judged on the unloaded step times
//   without a margin, so a call whose deadline is longer than its measured unloaded time is
//   admitted whatever happened before;
// - a newcomer never joins a batch where it would make an admitted call late that is on time
//   without it: it is held back (its estimate includes the wait) or refused.
// Thread-safe.
#pragma once

#include <cstdint>
#include <optional>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/synchronization/mutex.h"
#include "absl/types/span.h"
#include "scheduling/batch_projection.h"
#include "scheduling/clock.h"
#include "scheduling/estimate_margin.h"
#include "scheduling/step_times.h"
#include "scheduling/work.h"

namespace equidiff::server {

struct AdmissionOptions {
  bool reject_late = true;  // refuse calls that cannot finish in time (else only estimate)
  double fixed_margin = 0;  // > 0: this margin always; 0: measured (estimate_margin.h)
  int compute_threads = 1;
  int max_batch_rows = 320;
};

// Where a call is judged.
struct AdmissionPoint {
  // On arrival, behind the queued calls `queued` (in order; the scheduler's queue).
  static AdmissionPoint Arrival(absl::Span<const StartedCall> queued = {}) { return {false, queued, {}}; }
  // When a compute thread whose started calls are `started` (in start order) starts it.
  static AdmissionPoint Start(absl::Span<const StartedCall> started) { return {true, {}, started}; }
  bool at_start = false;
  absl::Span<const StartedCall> queued;   // arrival only; the caller's, valid during the call
  absl::Span<const StartedCall> started;  // start only; likewise
};

// When a call would finish, from now, before the margin.
struct CompletionEstimate {
  double start_s = 0;    // until it starts on its compute thread (its queue ahead, any hold)
  double finish_s = 0;   // until its last row ends
  int iterations = 0;    // of its sampler
  int queued_ahead = 0;  // queued calls projected ahead of it on its thread
  bool idle = false;     // judged on an idle server: unloaded step times, no margin
  bool held = false;     // held back: starting at once would make an admitted call late
  double total_s() const { return finish_s; }
};

class AdmissionPolicy {
 public:
  AdmissionPolicy(AdmissionOptions options, const TimeSource& clock);

  // --- What the compute threads report.
  // A step of `rows` rows that took `compute_s` (the step and the busy time since the last one).
  void ObserveStep(int rows, double compute_s) { steps_.Observe(rows, compute_s); }
  // Compute thread `thread` runs `started` (in start order).
  void ReportThread(int thread, std::vector<StartedCall> started);
  // A call estimated at `estimated_s` took `actual_s` from acceptance (what the margin learns).
  void ObserveCall(double actual_s, double estimated_s) { margin_.Observe(actual_s, estimated_s); }

  // --- Decisions.
  bool known() const { return steps_.known(); }
  double margin() const { return margin_.margin(); }
  // nullopt until enough steps were seen to estimate anything.
  std::optional<CompletionEstimate> Estimate(int rows, int iterations, const AdmissionPoint& at) const;
  // OK, or DEADLINE_EXCEEDED whose message gives the estimate's terms. On arrival it records
  // the estimate in work.estimate_s; a call refused at its start gets work.projected_s (when it
  // would have finished, from its acceptance), which the margin learns from. At a start,
  // `must_wait` (if given) says whether the call, admitted, is held back: it may not start yet.
  absl::Status Judge(Work& work, const AdmissionPoint& at, bool* must_wait = nullptr) const;

 private:
  // The thread a call arriving behind `queued` would run on, and the queued calls that would
  // run there before it (queued calls go to the threads in turn, least loaded first).
  struct Placement {
    std::vector<StartedCall> started, queued_ahead;
    bool idle = false;
  };
  Placement Place(absl::Span<const StartedCall> queued) const;
  // The newcomer projected behind `queued_ahead` beside `started`, held back as long as starting
  // would make a call late that is on time without it (by the margin's measure).
  CompletionEstimate Project(absl::Span<const StartedCall> started, absl::Span<const StartedCall> queued_ahead,
                             int rows, int iterations, bool idle) const;

  const AdmissionOptions options_;
  const TimeSource& clock_;
  StepTimes steps_;
  EstimateMargin margin_;
  mutable absl::Mutex mu_;
  std::vector<std::vector<StartedCall>> threads_ ABSL_GUARDED_BY(mu_);  // started calls, per thread
};

}  // namespace equidiff::server
