// One accepted request on its way through the scheduler: its prepared scenes, its rows'
// progress, its deadline and cancellation flag, and the callbacks that report back to the
// gRPC layer. Owned jointly (shared_ptr) by the handler and the scheduler. No protobuf here:
// the service layer alone turns requests and results into messages.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/synchronization/mutex.h"
#include "scheduling/clock.h"
#include "equidiff/engine.h"
#include "scheduling/prepared_request.h"

namespace equidiff::server {

struct Work : std::enable_shared_from_this<Work> {
  PreparedRequest request;
  // The weights this call runs on, pinned when it was prepared (model_slot.h): a reload never
  // changes them under a running call. nullptr: the scheduler's own engine (tests).
  std::shared_ptr<const Engine> engine;
  std::string model_version;  // how replies and logs name `engine` (empty with no engine)
  std::optional<Clock::time_point> deadline;  // on the scheduler's clock
  std::atomic<bool> cancelled{false};
  std::atomic<bool> deadline_passed{false};  // gRPC cancelled the call because its deadline passed
  // When gRPC cancelled it at the client's deadline: how long before ours that came (set before
  // deadline_passed; what admission's reply reserve learns, deadline_reserve.h).
  std::atomic<double> client_deadline_lead_s{0};
  Clock::time_point accepted;  // set by Scheduler::Submit
  // Admission's estimate of acceptance to finish, in seconds (0: none made), and, for a call
  // refused when it left the queue, when it would have finished: what EstimateMargin learns from.
  double estimate_s = 0;
  double projected_s = 0;

  // Called on the scheduler's completion thread (completion_executor.h), never on a compute
  // thread: on_snapshot (optional) after every request.snapshot_every iterations, with the
  // states copied at that iteration; on_done exactly once, after the last snapshot, with OK and
  // `samples` filled, or the error. wants_snapshot (optional) is asked on the compute thread
  // before a snapshot is copied, so it must be cheap: false skips this one (a slow reader).
  using States = std::vector<std::vector<std::vector<Point>>>;  // [target][sample][step]
  std::function<void(const Work&, int iteration, int next_k, const States& states)> on_snapshot;
  std::function<bool()> wants_snapshot;
  std::function<void(const absl::Status&, Work&)> on_done;
  // Bytes of snapshot states copied and not yet delivered: past kMaxQueuedSnapshotBytes (the
  // same bound as a stream's unsent bytes, api/service.cc) more are skipped, so a stream cannot
  // pile copies up behind a busy completion thread.
  static constexpr int64_t kMaxQueuedSnapshotBytes = 4 << 20;
  std::atomic<int64_t> snapshot_bytes_queued{0};

  // Filled by the scheduler.
  Schedule schedule;  // at Submit
  // Written once by EnsureEncoded (work_encoding.h) under encoding.mu; read after it returned.
  std::vector<SceneContext> contexts;
  std::vector<Eigen::Matrix2f> noise_frames;  // per target: its heading frame in the compute frame, as Engine::Run
  struct Encoding {
    absl::Mutex mu;  // held for the whole encoding, so a second caller waits for the first
    bool done ABSL_GUARDED_BY(mu) = false;
    absl::Status status ABSL_GUARDED_BY(mu);
  } encoding;
  std::atomic<bool> prefetch_claimed{false};  // the prefetch thread took it (or passed it over)
  std::vector<std::vector<std::vector<Point>>> samples;  // [target][sample][step], world frame
  std::vector<int> slots;  // per row (target * samples + i): batch slot, -1 if not running
  int next_row = 0;        // rows below this have been admitted
  int rows_done = 0;
  int rows_running = 0;    // rows in the batch now
  double queue_ms = 0, context_ms = 0, diffusion_ms = 0, total_ms = 0;
  Clock::time_point diffusion_start;

  int total_rows() const { return static_cast<int>(request.targets.size()) * request.samples; }
  int rows_waiting() const { return total_rows() - next_row; }
  // A streamed request's rows run together (all in one batch), so each snapshot is of every
  // sample at the same iteration.
  bool streams() const { return static_cast<bool>(on_snapshot); }
  // What the request costs to run: rows x its sampler's iterations (schedule set at Submit).
  int64_t row_steps() const { return static_cast<int64_t>(total_rows()) * schedule.iterations(); }
};

// gRPC cancels a call when its deadline passes, and our copy of the deadline (converted from
// the system clock) can lag the real one by a little: a cancellation this close to the
// deadline is reported as the deadline.
inline constexpr auto kDeadlineSlack = std::chrono::milliseconds(20);

inline bool Expired(const Work& w, Clock::time_point now) {
  return w.deadline_passed ||
         (w.deadline && (now > *w.deadline || (w.cancelled && now > *w.deadline - kDeadlineSlack)));
}

}  // namespace equidiff::server
