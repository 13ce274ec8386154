// One compute thread's share of the scheduler: its DiffusionBatch and the requests admitted to
// it. Between two diffusion steps it starts new requests (encoding their scenes once), fills
// free rows, steps, harvests finished rows, sends snapshots and retires finished, cancelled and
// expired requests. Used by one thread only, so it needs no lock.
#pragma once

#include <functional>
#include <memory>
#include <vector>

#include "absl/status/status.h"
#include "equidiff/engine.h"
#include "metrics.h"
#include "work.h"

namespace equidiff::server {

class BatchRunner {
 public:
  // `finish` reports a request's end (after its rows have left the batch).
  using FinishFn = std::function<void(Work&, const absl::Status&)>;
  BatchRunner(const Engine& engine, int max_rows, int step_threads, Metrics* metrics, const TimeSource& clock,
              FinishFn finish);

  bool idle() const { return active_.empty(); }
  int rows() const { return batch_.active(); }
  // Batch rows no admitted request is still waiting for.
  int room() const;

  // A request taken from the queue: rejected if it expired or was cancelled there, otherwise
  // encoded and admitted.
  void Start(std::shared_ptr<Work> work);
  // Gives free rows to admitted requests that still have rows waiting.
  void FillRows();
  // One diffusion step, then harvest, snapshots and retirement.
  void Step();
  // Ends every admitted request with `status` (shutdown).
  void AbortAll(const absl::Status& status);

 private:
  void Finish(Work& work, const absl::Status& status);
  void Harvest();
  void SendSnapshot(Work& work);
  void Retire();
  void ReportActiveRows();

  const Engine& engine_;
  Metrics* metrics_;
  const TimeSource& clock_;
  FinishFn finish_;
  DiffusionBatch batch_;
  std::vector<std::shared_ptr<Work>> active_;  // admitted, not finished
  int reported_rows_ = 0;                      // this thread's part of equidiff_active_rows
};

}  // namespace equidiff::server
