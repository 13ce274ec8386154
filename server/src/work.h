// One accepted request on its way through the scheduler: its prepared scenes, its rows'
// progress, its deadline and cancellation flag, and the callbacks that report back to the
// gRPC layer. Owned jointly (shared_ptr) by the handler and the scheduler.
#pragma once

#include <atomic>
#include <chrono>
#include <functional>
#include <optional>
#include <vector>

#include "absl/status/status.h"
#include "equidiff/engine.h"
#include "request_parser.h"

namespace equidiff::server {

using Clock = std::chrono::steady_clock;

struct Work {
  PreparedRequest request;
  std::optional<Clock::time_point> deadline;
  std::atomic<bool> cancelled{false};
  Clock::time_point accepted = Clock::now();

  // Called on a scheduler thread. on_snapshot (optional) after every request.snapshot_every
  // iterations; on_done exactly once, with OK and `samples` filled, or the error.
  using States = std::vector<std::vector<std::vector<Point>>>;  // [target][sample][step]
  std::function<void(const Work&, int iteration, int next_k, const States& states)> on_snapshot;
  std::function<void(const absl::Status&, Work&)> on_done;

  // Filled by the scheduler.
  std::vector<SceneContext> contexts;
  Schedule schedule;
  std::vector<std::vector<std::vector<Point>>> samples;  // [target][sample][step], world frame
  std::vector<int> slots;  // per row (target * samples + i): batch slot, -1 if not running
  int next_row = 0;        // rows below this have been admitted
  int rows_done = 0;
  double queue_ms = 0, context_ms = 0, diffusion_ms = 0;
  Clock::time_point diffusion_start;

  int total_rows() const { return static_cast<int>(request.targets.size()) * request.samples; }
};

}  // namespace equidiff::server
