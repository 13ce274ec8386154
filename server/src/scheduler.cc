#include "scheduler.h"

#include <algorithm>

#include "absl/strings/str_cat.h"
#include "spdlog/spdlog.h"

namespace equidiff::server {
namespace {

double Ms(Clock::duration d) { return std::chrono::duration<double, std::milli>(d).count(); }

// gRPC cancels a call when its deadline passes, and our copy of the deadline (converted from
// the system clock) can lag the real one by a little: a cancellation this close to the
// deadline is reported as the deadline.
constexpr auto kDeadlineSlack = std::chrono::milliseconds(20);

bool Expired(const Work& w, Clock::time_point now) {
  return w.deadline && (now > *w.deadline || (w.cancelled && now > *w.deadline - kDeadlineSlack));
}

}  // namespace

Scheduler::Scheduler(const Engine& engine, SchedulerOptions options, Metrics* metrics)
    : engine_(engine), options_(options), metrics_(metrics) {
  for (int i = 0; i < std::max(1, options_.compute_threads); ++i) threads_.emplace_back([this, i] { Loop(i); });
}

Scheduler::~Scheduler() {
  {
    std::lock_guard<std::mutex> l(mu_);
    accepting_ = false;
    stop_ = true;
  }
  cv_.notify_all();
  for (auto& t : threads_) t.join();
}

absl::Status Scheduler::Submit(std::shared_ptr<Work> work) {
  {
    std::lock_guard<std::mutex> l(mu_);
    if (!accepting_) return absl::UnavailableError("server is shutting down");
    if (static_cast<int>(queue_.size()) >= options_.max_queue_size)
      return absl::ResourceExhaustedError(
          absl::StrCat("queue full: ", queue_.size(), " requests waiting (--max_queue_size=", options_.max_queue_size, ")"));
    work->accepted = Clock::now();
    queue_.push_back(std::move(work));
    ++in_flight_;
    metrics_->SetQueueDepth(static_cast<int>(queue_.size()));
  }
  cv_.notify_one();
  return absl::OkStatus();
}

int Scheduler::queue_depth() const {
  std::lock_guard<std::mutex> l(mu_);
  return static_cast<int>(queue_.size());
}

bool Scheduler::Drain(Clock::time_point deadline) {
  std::unique_lock<std::mutex> l(mu_);
  accepting_ = false;
  const bool done = idle_cv_.wait_until(l, deadline, [this] { return in_flight_ == 0; });
  if (!done) {
    for (auto& w : queue_) w->cancelled = true;
    stop_ = true;  // threads cancel their active work and exit
  }
  cv_.notify_all();
  return done;
}

void Scheduler::Finish(Work& work, DiffusionBatch& batch, const absl::Status& status) {
  for (int& slot : work.slots)
    if (slot >= 0) {
      batch.Remove(slot);
      slot = -1;
    }
  if (work.diffusion_start != Clock::time_point{}) work.diffusion_ms = Ms(Clock::now() - work.diffusion_start);
  if (status.ok()) {
    metrics_->SamplesDone(work.total_rows());
    metrics_->RequestCompute(work.diffusion_ms / 1e3);
  }
  if (work.on_done) work.on_done(status, work);
  std::lock_guard<std::mutex> l(mu_);
  if (--in_flight_ == 0) idle_cv_.notify_all();
}

// Encodes a newly admitted request's scenes (once) and adds as many of its rows as fit.
void Scheduler::Admit(std::shared_ptr<Work>& w, DiffusionBatch& batch, std::vector<std::shared_ptr<Work>>& active) {
  if (w->contexts.empty()) {
    const auto t0 = Clock::now();
    w->queue_ms = Ms(t0 - w->accepted);
    metrics_->QueueTime(w->queue_ms / 1e3);
    auto schedule = engine_.MakeSchedule(w->request.sampler);
    if (!schedule.ok()) return Finish(*w, batch, schedule.status());
    w->schedule = std::move(*schedule);
    // Each agent's GRU runs once for the whole request, shared by every target it is near.
    std::vector<TargetRef> refs;
    for (const auto& t : w->request.targets) refs.push_back(t.ref);
    auto contexts = engine_.EncodeTargets(w->request.agents, refs);
    if (!contexts.ok()) return Finish(*w, batch, contexts.status());
    w->contexts = std::move(*contexts);
    w->samples.assign(w->request.targets.size(),
                      std::vector<std::vector<Point>>(w->request.samples, std::vector<Point>(engine_.config().future_len)));
    w->slots.assign(w->total_rows(), -1);
    w->context_ms = Ms(Clock::now() - t0);
    w->diffusion_start = Clock::now();
    active.push_back(w);
  }
  const int per_target = w->request.samples;
  while (w->next_row < w->total_rows() && !batch.full()) {
    const int r = w->next_row++;
    const int target = r / per_target, sample = r % per_target;
    RowSpec spec{&w->contexts[target], &w->schedule, w->request.seed + static_cast<uint64_t>(target),
                 static_cast<uint64_t>(sample), nullptr, static_cast<uint64_t>(r)};
    w->slots[r] = batch.Add(spec);
  }
}

void Scheduler::Loop(int thread_index) {
  DiffusionBatch batch(engine_.params(), options_.max_batch_rows, options_.step_threads);
  std::vector<std::shared_ptr<Work>> active;  // admitted, not finished
  std::vector<double> pos(2 * engine_.config().future_len);
  while (true) {
    std::vector<std::shared_ptr<Work>> fresh;
    bool stopping;
    {
      std::unique_lock<std::mutex> l(mu_);
      if (active.empty()) {
        cv_.wait(l, [&] { return stop_ || !queue_.empty(); });
        if (queue_.empty() && stop_) break;
        // Idle thread: give concurrent requests a moment to arrive and share the first step.
        if (options_.max_queue_delay_ms > 0 && !stop_) {
          const auto until = queue_.front()->accepted + std::chrono::duration_cast<Clock::duration>(
                                                            std::chrono::duration<double, std::milli>(options_.max_queue_delay_ms));
          cv_.wait_until(l, until, [&] {
            int rows = 0;
            for (auto& w : queue_) rows += w->total_rows();
            return stop_ || rows >= options_.max_batch_rows;
          });
        }
      }
      if (stop_) {
        for (auto& w : queue_) fresh.push_back(std::move(w));
        queue_.clear();
      } else {
        // Queued requests that were cancelled or expired leave the queue at once.
        const auto now = Clock::now();
        for (auto it = queue_.begin(); it != queue_.end();) {
          if ((*it)->cancelled || Expired(**it, now)) {
            fresh.push_back(std::move(*it));
            it = queue_.erase(it);
          } else {
            ++it;
          }
        }
        int room = batch.capacity() - batch.active();
        for (auto& w : active) room -= w->total_rows() - w->next_row;
        while (!queue_.empty() && room > 0) {
          room -= queue_.front()->total_rows();
          fresh.push_back(std::move(queue_.front()));
          queue_.pop_front();
        }
      }
      metrics_->SetQueueDepth(static_cast<int>(queue_.size()));
      stopping = stop_;
    }
    if (stopping) {
      for (auto& w : fresh) Finish(*w, batch, absl::UnavailableError("server shut down before the request ran"));
      for (auto& w : active) Finish(*w, batch, absl::UnavailableError("server shut down during diffusion"));
      active.clear();
      break;
    }
    const auto now = Clock::now();
    for (auto& w : fresh) {
      // Deadline first: an expired call is also cancelled by gRPC, and the deadline is the cause.
      if (Expired(*w, now)) {
        Finish(*w, batch, absl::DeadlineExceededError("deadline passed while queued"));
        continue;
      }
      if (w->cancelled) {
        Finish(*w, batch, absl::CancelledError("cancelled by the client while queued"));
        continue;
      }
      Admit(w, batch, active);
    }
    // Partially admitted requests get the rows that freed up.
    for (auto& w : active)
      if (w->next_row < w->total_rows() && !batch.full()) Admit(w, batch, active);
    if (batch.active() == 0) continue;

    const auto t0 = Clock::now();
    const int rows = batch.active();
    batch.Step();
    metrics_->BatchStep(rows, std::chrono::duration<double>(Clock::now() - t0).count());
    metrics_->SetActiveRows(rows);
    spdlog::trace("thread {} step: {} rows, {} requests", thread_index, rows, active.size());

    const std::vector<int> done = batch.finished();
    for (int slot : done) {
      const int r = static_cast<int>(batch.spec(slot).tag);
      Work* w = nullptr;
      for (auto& a : active)
        if (r < a->total_rows() && a->slots[r] == slot) { w = a.get(); break; }
      batch.Positions(slot, pos.data());
      auto& out = w->samples[r / w->request.samples][r % w->request.samples];
      for (size_t t = 0; t < out.size(); ++t) out[t] = {pos[2 * t], pos[2 * t + 1]};
      batch.Remove(slot);
      w->slots[r] = -1;
      ++w->rows_done;
    }
    const auto after = Clock::now();
    for (auto it = active.begin(); it != active.end();) {
      Work& w = **it;
      absl::Status status;
      bool finished = false;
      if (w.rows_done == w.total_rows()) {
        finished = true;
      } else if (Expired(w, after)) {
        status = absl::DeadlineExceededError("deadline passed during diffusion");
        finished = true;
      } else if (w.cancelled) {
        status = absl::CancelledError("cancelled by the client during diffusion");
        finished = true;
      } else if (w.on_snapshot && w.slots[0] >= 0) {
        const int it0 = batch.iteration(w.slots[0]);
        if (it0 % w.request.snapshot_every == 0) {
          // Current state of every running row, read as trajectories.
          std::vector<std::vector<std::vector<Point>>> states(w.request.targets.size());
          for (int r = 0; r < w.total_rows(); ++r) {
            if (w.slots[r] < 0) continue;
            batch.Positions(w.slots[r], pos.data());
            std::vector<Point> traj(pos.size() / 2);
            for (size_t t = 0; t < traj.size(); ++t) traj[t] = {pos[2 * t], pos[2 * t + 1]};
            states[r / w.request.samples].push_back(std::move(traj));
          }
          const int next_k = it0 < w.schedule.iterations() ? w.schedule.timesteps[it0] : -1;
          w.on_snapshot(w, it0, next_k, states);
        }
      }
      if (finished) {
        Finish(w, batch, status);
        it = active.erase(it);
      } else {
        ++it;
      }
    }
  }
}

}  // namespace equidiff::server
