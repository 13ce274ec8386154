// Admission: whether a call can finish before its deadline, decided in one place with one
// formula, at arrival (Scheduler::Submit) and again when a compute thread starts it
// (BatchRunner::Start). It owns the estimates the formula uses: the step times by batch size
// (step_times.h) and the margin learnt from how late calls ran (estimate_margin.h), and the
// compute threads' state (rows running, steps until a row frees). docs/admission.md states the
// formula and what the policy promises:
// - its estimates measure compute only: idle time never enters, and pauses and outlier steps
//   move them for a bounded number of steps or seconds;
// - it cannot lock itself out: on an idle server a call is judged on the unloaded step times
//   without a margin, so a call whose deadline is longer than its measured unloaded time is
//   admitted whatever happened before.
// Thread-safe.
#pragma once

#include <cstdint>
#include <optional>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/types/span.h"
#include "absl/synchronization/mutex.h"
#include "scheduling/clock.h"
#include "scheduling/deadline_reserve.h"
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
  // On arrival: the row-steps queued ahead of it; it waits for the soonest free batch row.
  static AdmissionPoint Arrival(int64_t queued_row_steps) { return {queued_row_steps, std::nullopt, {}}; }
  // When a compute thread starts it: nothing ahead; it joins a batch whose started calls hold or
  // wait for `rows` rows, and whose running rows end in `rows_end_in` steps (ascending).
  static AdmissionPoint Start(int rows, absl::Span<const int> rows_end_in = {}) { return {0, rows, rows_end_in}; }
  int64_t queued_row_steps = 0;
  std::optional<int> starting_beside_rows;
  absl::Span<const int> rows_end_in;  // Start only; the caller's, valid during the call
};

// Steps until a call's last rows can start in a batch that has no room for them: its rows beyond
// the room start as rows end, those running now (ending in `rows_end_in` steps, ascending) and its
// own first `own_rows`, which end after its `iterations`. 0 if `beyond_room` <= 0.
int StepsUntilRowsFree(absl::Span<const int> rows_end_in, int beyond_room, int own_rows, int iterations);

// Seconds from now until a call finishes, before the margin: the terms of the formula.
struct CompletionEstimate {
  double wait_s = 0;   // until a batch row frees, or until its rows beyond the batch's room can start
  double queue_s = 0;  // the queued work ahead, at every compute thread's full-batch rate
  int waves = 1;       // batch-fulls of its own rows, run one after another
  int iterations = 0;  // of its sampler
  int batch_rows = 0;  // the batch its rows step in
  double step_s = 0;   // one step of that batch
  bool idle = false;   // judged on an idle server: unloaded step times, no margin
  double total_s() const { return wait_s + queue_s + waves * iterations * step_s; }
};

class AdmissionPolicy {
 public:
  AdmissionPolicy(AdmissionOptions options, const TimeSource& clock);

  // --- What the compute threads report.
  // A step of `rows` rows that took `compute_s` (the step and the busy time since the last one).
  void ObserveStep(int rows, double compute_s) { steps_.Observe(rows, compute_s); }
  // Compute thread `thread`'s started calls hold or wait for `rows` rows; its running rows end in
  // `rows_end_in` steps (ascending; as many as --max_batch_rows: the batch is full).
  void ReportThread(int thread, int rows, std::vector<int> rows_end_in);
  // A call estimated at `estimated_s` took `actual_s` from acceptance (what the margin learns).
  void ObserveCall(double actual_s, double estimated_s) { margin_.Observe(actual_s, estimated_s); }
  // gRPC cancelled a call because the client's deadline passed, `lead_s` before ours.
  void ObserveDeadlineLead(double lead_s) { reserve_.ObserveLead(lead_s); }

  // --- Decisions.
  bool known() const { return steps_.known(); }
  double margin() const { return margin_.margin(); }
  // nullopt until enough steps were seen to estimate anything.
  std::optional<CompletionEstimate> Estimate(int rows, int iterations, const AdmissionPoint& at) const;
  // OK, or DEADLINE_EXCEEDED whose message gives the estimate's terms. On arrival it records
  // the estimate in work.estimate_s; a call refused at its start gets work.projected_s (when it
  // would have finished, from its acceptance), which the margin learns from.
  absl::Status Judge(Work& work, const AdmissionPoint& at) const;

 private:
  struct ThreadState {
    int rows = 0;
    std::vector<int> rows_end_in;
  };
  // Steps until a thread's batch has a free row: 0 unless it is full.
  int StepsUntilFree(const ThreadState& t) const;
  bool Idle(const AdmissionPoint& at) const;
  double WaitForRowSeconds() const;

  const AdmissionOptions options_;
  const TimeSource& clock_;
  StepTimes steps_;
  EstimateMargin margin_;
  DeadlineReserve reserve_;
  mutable absl::Mutex mu_;
  std::vector<ThreadState> threads_ ABSL_GUARDED_BY(mu_);
};

}  // namespace equidiff::server
