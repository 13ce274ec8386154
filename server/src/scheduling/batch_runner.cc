#include "scheduling/batch_runner.h"

#include <limits>

#include "spdlog/spdlog.h"
#include "scheduling/work_encoding.h"

namespace equidiff::server {
namespace {

double Ms(Clock::duration d) { return std::chrono::duration<double, std::milli>(d).count(); }

}  // namespace

BatchRunner::BatchRunner(const Engine* engine, int index, int max_rows, int step_threads, Metrics* metrics,
                         const TimeSource& clock, AdmissionPolicy* admission, FinishFn finish, SnapshotFn snapshot,
                         StepHook after_step)
    : engine_(engine),
      metrics_(metrics),
      clock_(clock),
      index_(index),
      admission_(admission),
      finish_(std::move(finish)),
      snapshot_(std::move(snapshot)),
      after_step_(std::move(after_step)),
      max_rows_(max_rows),
      step_threads_(step_threads) {}

bool BatchRunner::PrepareBatch() {
  const Work* next = nullptr;
  for (const auto& w : active_)
    if (w->rows_waiting() > 0) {
      next = w.get();
      break;
    }
  if (!next) return true;
  const Engine* want = EngineOf(*next);
  if (batch_ && want == batch_engine_) return true;
  if (batch_ && batch_->active() > 0) return false;  // drain the other engine's rows first
  batch_.reset();
  batch_engine_pin_ = next->engine;
  batch_engine_ = want;
  batch_ = std::make_unique<DiffusionBatch>(want->params(), max_rows_, step_threads_, want->bf16_weights());
  return true;
}

int BatchRunner::wanted_rows() const {
  int rows = 0;
  for (const auto& w : active_) rows += w->rows_running + w->rows_waiting();
  return rows;
}

std::vector<int> BatchRunner::RowsEndIn() const {
  std::vector<int> steps;
  if (!batch_) return steps;
  steps.reserve(batch_->active());
  for (const auto& w : active_)
    for (int slot : w->slots)
      if (slot >= 0) steps.push_back(w->schedule.iterations() - batch_->iteration(slot));
  std::sort(steps.begin(), steps.end());
  return steps;
}

int BatchRunner::room() const {
  const int share = max_rows_ / (static_cast<int>(active_.size()) + 1);
  int room = free_rows();
  for (const auto& w : active_) room -= std::min(w->rows_waiting(), share);
  return room;
}

void BatchRunner::Finish(Work& work, const absl::Status& status) {
  for (int& slot : work.slots)
    if (slot >= 0) {
      batch_->Remove(slot);
      slot = -1;
    }
  const auto now = clock_.Now();
  if (work.diffusion_start != Clock::time_point{}) work.diffusion_ms = Ms(now - work.diffusion_start);
  work.total_ms = Ms(now - work.accepted);
  if (status.ok()) {
    metrics_->SamplesDone(work.total_rows());
    metrics_->RequestCompute(work.diffusion_ms / 1e3);
  }
  finish_(work, status);
}

void BatchRunner::Start(std::shared_ptr<Work> w) {
  // Deadline first: an expired call is also cancelled by gRPC, and the deadline is the cause.
  if (Expired(*w, clock_.Now())) return Finish(*w, absl::DeadlineExceededError("deadline passed while queued"));
  if (w->cancelled) return Finish(*w, absl::CancelledError("cancelled by the client while queued"));
  const auto t0 = clock_.Now();
  const std::vector<int> rows_end_in = RowsEndIn();
  if (auto s = admission_->Judge(*w, AdmissionPoint::Start(wanted_rows(), rows_end_in)); !s.ok())
    return Finish(*w, s);
  w->queue_ms = Ms(t0 - w->accepted);
  metrics_->QueueTime(w->queue_ms / 1e3);
  // Usually done already by the scheduler's prefetch thread while the request was queued.
  if (auto s = EnsureEncoded(*EngineOf(*w), clock_, *w); !s.ok()) return Finish(*w, s);
  w->samples.assign(w->request.targets.size(), std::vector<std::vector<Point>>(w->request.samples));
  w->slots.assign(w->total_rows(), -1);
  w->diffusion_start = clock_.Now();
  active_.push_back(std::move(w));
}

void BatchRunner::AddRow(Work& w) {
  const int r = w.next_row++;
  const int target = r / w.request.samples, sample = r % w.request.samples;
  RowSpec spec{&w.contexts[target], &w.schedule, w.request.seed + static_cast<uint64_t>(target),
               static_cast<uint64_t>(sample), &w.noise_frames[target], static_cast<uint64_t>(r)};
  w.slots[r] = batch_->Add(spec);
  ++w.rows_running;
}

void BatchRunner::FillRows() {
  if (!PrepareBatch()) return ReportState();  // draining the previous engine's rows
  // Only requests of the batch's engine get rows (the others wait for their batch).
  auto fits = [this](const Work& w) { return EngineOf(w) == batch_engine_; };
  // Streams first, all rows at once: free rows are kept for a waiting stream until it fits.
  for (auto& w : active_) {
    if (!w->streams() || w->next_row > 0 || !fits(*w)) continue;
    if (free_rows() < w->total_rows()) return ReportState();
    while (w->rows_waiting() > 0) AddRow(*w);
  }
  while (batch_ && !batch_->full()) {
    Work* next = nullptr;
    for (auto& w : active_)
      if (w->rows_waiting() > 0 && fits(*w) && (!next || std::pair(w->rows_running, w->rows_done) <
                                                  std::pair(next->rows_running, next->rows_done)))
        next = w.get();
    if (!next) break;
    AddRow(*next);
  }
  ReportState();
}

void BatchRunner::Step() {
  const auto t0 = clock_.Now();
  const int rows = batch_->active();
  batch_->Step();
  if (after_step_) after_step_(rows);
  const auto t1 = clock_.Now();
  const double seconds = std::chrono::duration<double>(t1 - t0).count();
  metrics_->BatchStep(rows, seconds);
  // Admission's estimates use the step's share of the loop's period: the step itself plus the
  // work done since the previous one ended. Counting the step alone made them optimistic by
  // the encoding and bookkeeping between steps, and admitted calls expired under overload.
  const double between = last_step_end_ ? std::chrono::duration<double>(t0 - *last_step_end_).count() : 0.0;
  admission_->ObserveStep(rows, seconds + between);
  last_step_end_ = t1;
  spdlog::trace("step: {} rows, {} requests", rows, active_.size());
  Harvest();
  Retire();
  if (active_.empty()) NoteIdle();  // what follows is waiting for requests, not compute
  ReportState();
}

void BatchRunner::Harvest() {
  batch_->HarvestFinished([&](const RowSpec& row, std::vector<Point>&& traj) {
    const int r = static_cast<int>(row.tag);
    for (auto& w : active_)
      if (r < w->total_rows() && w->slots[r] >= 0 && &w->schedule == row.schedule) {
        w->samples[r / w->request.samples][r % w->request.samples] = std::move(traj);
        w->slots[r] = -1;
        --w->rows_running;
        ++w->rows_done;
        return;
      }
  });
}

// The current state of every running row of the request, copied as trajectories and handed
// over for delivery; skipped while the client is not reading or too many copies wait.
void BatchRunner::SendSnapshot(const std::shared_ptr<Work>& work) {
  Work& w = *work;
  const int iteration = batch_->iteration(w.slots[0]);
  if (iteration % w.request.snapshot_every != 0) return;
  if (w.wants_snapshot && !w.wants_snapshot()) return;
  // The copy's size is known before it is made: a snapshot over the bound is skipped uncopied.
  const int64_t expected_bytes =
      static_cast<int64_t>(w.rows_running) * EngineOf(w)->params().config.future_len * sizeof(Point);
  if (w.snapshot_bytes_queued.load() + expected_bytes > Work::kMaxQueuedSnapshotBytes) {
    metrics_->StreamSnapshotDropped();
    return;
  }
  Work::States states(w.request.targets.size());
  int64_t bytes = 0;  // what the copy holds, which the delivery subtracts again
  for (int r = 0; r < w.total_rows(); ++r) {
    if (w.slots[r] < 0) continue;
    std::vector<Point> traj;
    batch_->Trajectory(w.slots[r], traj);
    bytes += static_cast<int64_t>(traj.size() * sizeof(Point));
    states[r / w.request.samples].push_back(std::move(traj));
  }
  const int next_k = iteration < w.schedule.iterations() ? w.schedule.timesteps[iteration] : -1;
  w.snapshot_bytes_queued.fetch_add(bytes);
  snapshot_(work, iteration, next_k, bytes, std::move(states));
}

void BatchRunner::Retire() {
  const auto now = clock_.Now();
  for (auto it = active_.begin(); it != active_.end();) {
    Work& w = **it;
    std::optional<absl::Status> end;
    if (w.rows_done == w.total_rows()) {
      end = absl::OkStatus();
    } else if (Expired(w, now)) {
      end = absl::DeadlineExceededError(w.next_row == 0 ? "deadline passed while queued for batch rows"
                                                        : "deadline passed during diffusion");
    } else if (w.cancelled) {
      end = absl::CancelledError(w.next_row == 0 ? "cancelled by the client while queued for batch rows"
                                                 : "cancelled by the client during diffusion");
    } else if (w.on_snapshot && w.slots[0] >= 0) {
      SendSnapshot(*it);
    }
    if (end) {
      Finish(w, *end);
      it = active_.erase(it);
    } else {
      ++it;
    }
  }
}

void BatchRunner::AbortAll(const absl::Status& status) {
  for (auto& w : active_) Finish(*w, status);
  active_.clear();
  ReportState();
}

// For admission's estimates: the rows this thread runs and how long a newcomer waits for one.
void BatchRunner::ReportToAdmission() {
  admission_->ReportThread(index_, wanted_rows(), RowsEndIn());
}

void BatchRunner::ReportState() {
  ReportToAdmission();
  metrics_->AddActiveRows(rows() - reported_rows_);
  reported_rows_ = rows();
}

}  // namespace equidiff::server
