// One compute thread's share of the scheduler: its DiffusionBatch and the requests admitted to
// it. Between two diffusion steps it starts new requests (encoding their scenes once), fills
// free rows, steps, harvests finished rows, sends snapshots and retires finished, cancelled and
// expired requests. Used by one thread only, so it needs no lock.
//
// A batch runs one engine's weights (a DiffusionBatch is built for one engine). Every request
// pins the engine it was admitted with (Work::engine), so after a weights reload
// (ops/model_manager.h) the runner may hold requests of two engines: when the earliest started
// request with rows still waiting is of another engine than the batch's, the runner gives no
// more rows to anyone, lets the batch drain, and then builds a batch for that engine. So no
// batch ever mixes weights, requests keep their order, and an engine is freed once the last
// request and batch holding it are gone (an idle runner keeps its last batch until its next
// request). The batch is built when the first request comes.
#pragma once

#include <algorithm>
#include <atomic>
#include <functional>
#include <memory>
#include <optional>
#include <vector>

#include "absl/status/status.h"
#include "equidiff/engine.h"
#include "ops/metrics.h"
#include "scheduling/admission_policy.h"
#include "scheduling/work.h"

namespace equidiff::server {

class BatchRunner {
 public:
  // `finish` reports a request's end (after its rows have left the batch); `snapshot` hands a
  // stream's states copied at `iteration` over for delivery (off this thread: scheduler.cc).
  using FinishFn = std::function<void(Work&, const absl::Status&)>;
  using SnapshotFn =
      std::function<void(std::shared_ptr<Work>, int iteration, int next_k, int64_t bytes, Work::States&&)>;
  // `after_step` (may be empty) runs right after each diffusion step.
  using StepHook = std::function<void(int rows)>;
  // Reports every step and its state to `admission` (shared by every runner), which also
  // judges each request again when it leaves the queue.
  // `engine` runs requests without an engine of their own (nullptr: every request has one).
  BatchRunner(const Engine* engine, int index, int max_rows, int step_threads, Metrics* metrics,
              const TimeSource& clock, AdmissionPolicy* admission, FinishFn finish, SnapshotFn snapshot,
              StepHook after_step = {});

  bool idle() const { return active_.empty(); }
  int rows() const { return batch_ ? batch_->active() : 0; }
  int free_rows() const { return max_rows_ - rows(); }
  // Rows a newly started request could have: free rows less what the started requests are
  // still waiting for, each counted only up to the share a newcomer would get (capacity /
  // (started + 1)). So requests that fit start whole, first come first served, while a
  // request bigger than its share cannot keep everyone else out.
  int room() const;
  // How many more requests may start: no more requests than rows.
  int max_new_requests() const { return max_rows_ - static_cast<int>(active_.size()); }

  // A request taken from the queue: rejected if it expired or was cancelled there or can no
  // longer finish in time (AdmissionPolicy::Judge at its start), otherwise encoded and admitted.
  void Start(std::shared_ptr<Work> work);
  // Gives free rows to admitted requests with rows waiting, fairly: each free row goes to the
  // request with the fewest rows in the batch (then the fewest finished, then the earliest
  // admitted), so a small request starts at once beside a huge one instead of after it. A
  // stream's rows go in together (Work::streams), before anyone else's.
  void FillRows();
  // One diffusion step, then harvest, snapshots and retirement.
  void Step();
  // The thread found nothing to run: the time until its next step is idleness, not overhead.
  void NoteIdle() { last_step_end_.reset(); }
  // Rows the started requests hold or are waiting for (may exceed the batch's capacity: admission
  // counts a newcomer's rows beyond the room from it).
  int wanted_rows() const;
  // Steps until each running row ends, ascending (admission_policy.h: StepsUntilRowsFree).
  std::vector<int> RowsEndIn() const;
  // Ends every admitted request with `status` (shutdown).
  void AbortAll(const absl::Status& status);

 private:
  void Finish(Work& work, const absl::Status& status);
  void AddRow(Work& work);  // its next waiting row
  void Harvest();
  void SendSnapshot(const std::shared_ptr<Work>& work);
  void Retire();
  void ReportState();  // equidiff_active_rows and admission
  void ReportToAdmission();
  const Engine* EngineOf(const Work& w) const { return w.engine ? w.engine.get() : engine_; }
  // The engine the batch must run next (that of the earliest started request with rows
  // waiting; nullptr: none waiting); builds the batch for it once the current one is empty.
  // Returns whether rows may be added now.
  bool PrepareBatch();

  const Engine* const engine_;  // for requests without an engine of their own
  Metrics* metrics_;
  const TimeSource& clock_;
  const int index_;  // of this compute thread
  AdmissionPolicy* admission_;
  FinishFn finish_;
  SnapshotFn snapshot_;
  StepHook after_step_;
  const int max_rows_, step_threads_;
  const Engine* batch_engine_ = nullptr;            // what batch_ was built for
  std::shared_ptr<const Engine> batch_engine_pin_;  // keeps it alive (empty for engine_)
  std::unique_ptr<DiffusionBatch> batch_;           // after its engine's pin: destroyed first
  std::vector<std::shared_ptr<Work>> active_;  // admitted, not finished
  int reported_rows_ = 0;                      // this thread's part of equidiff_active_rows
  // End of the previous step while the thread has stayed busy: what runs between two steps
  // (intake, encoding new requests, harvesting) slows every row, so admission counts it. Reset
  // whenever the thread runs out of requests, so the time it then waits is never counted.
  std::optional<Clock::time_point> last_step_end_;
};

}  // namespace equidiff::server
