#include "scheduling/batch_projection.h"

#include <algorithm>
#include <limits>

namespace equidiff::server {
namespace {

struct Projected {
  std::vector<int> left;  // running rows: steps until each ends
  int waiting = 0;
  int iterations = 0;
  size_t index = 0;       // in the projection's finish_s
};

int Room(const std::vector<Projected>& calls, int capacity, int running) {
  auto unfinished = [](const Projected& c) { return !c.left.empty() || c.waiting > 0; };
  const int share = capacity / (static_cast<int>(std::count_if(calls.begin(), calls.end(), unfinished)) + 1);
  int room = capacity - running;
  for (const Projected& c : calls) room -= std::min(c.waiting, share);
  return room;
}

// Gives free rows to the calls with the fewest rows running, as BatchRunner::FillRows does.
void FillRows(std::vector<Projected>& calls, int capacity, int& running) {
  while (running < capacity) {
    Projected* next = nullptr;
    for (Projected& c : calls)
      if (c.waiting > 0 && (!next || c.left.size() < next->left.size())) next = &c;
    if (!next) return;
    next->left.push_back(next->iterations);
    --next->waiting;
    ++running;
  }
}

// The batch as it steps: started calls, the queue, the time.
class Stepper {
 public:
  Stepper(absl::Span<const StartedCall> started, absl::Span<const StartedCall> queued, int capacity,
          const std::function<double(int)>& step_s)
      : queued_(queued), capacity_(std::max(1, capacity)), step_s_(step_s) {
    for (const StartedCall& c : started) Add(c);
    result_.finish_s.assign(started.size() + queued.size(), 0.0);
  }

  Projection Run(int hold_last_steps) {
    while (true) {
      StartQueued(hold_last_steps);
      FillRows(calls_, capacity_, running_);
      if (running_ == 0) {
        if (next_queued_ == queued_.size()) {
          result_.steps = steps_;
          return result_;
        }
        StartNextQueued();  // the batch ran empty: the next one starts whatever holds it
        continue;
      }
      Advance(hold_last_steps);
    }
  }

 private:
  void Add(const StartedCall& c) {
    calls_.push_back({c.running_left, c.rows_waiting, std::max(1, c.iterations), calls_.size() + next_queued_});
    running_ += static_cast<int>(c.running_left.size());
  }
  void StartNextQueued() {
    if (next_queued_ + 1 == queued_.size()) result_.last_start_s = now_s_;
    const StartedCall& c = queued_[next_queued_];
    calls_.push_back({c.running_left, c.rows_waiting, std::max(1, c.iterations), Index(next_queued_)});
    running_ += static_cast<int>(c.running_left.size());
    ++next_queued_;
  }
  size_t Index(size_t queued) const { return result_.finish_s.size() - queued_.size() + queued; }
  bool Held(int hold_last_steps) const { return next_queued_ + 1 == queued_.size() && steps_ < hold_last_steps; }
  // As the scheduler takes them (RequestQueue::TakeForRoom): in order while the room lasts, each
  // taking its rows from it.
  void StartQueued(int hold_last_steps) {
    int room = Room(calls_, capacity_, running_);
    while (next_queued_ < queued_.size() && !Held(hold_last_steps) && room > 0) {
      room -= queued_[next_queued_].rows_waiting;
      StartNextQueued();
    }
  }
  // Until the next row ends (or the held call's hold is over) nothing changes: that many steps.
  void Advance(int hold_last_steps) {
    int steps = std::numeric_limits<int>::max();
    for (const Projected& c : calls_)
      for (int l : c.left) steps = std::min(steps, l);
    if (Held(hold_last_steps)) steps = std::min(steps, hold_last_steps - steps_);
    steps = std::max(steps, 1);
    now_s_ += steps * step_s_(running_);
    steps_ += steps;
    for (Projected& c : calls_) {
      for (int& l : c.left) l -= steps;
      const auto ended = std::remove_if(c.left.begin(), c.left.end(), [](int l) { return l <= 0; });
      running_ -= static_cast<int>(c.left.end() - ended);
      c.left.erase(ended, c.left.end());
      if (c.left.empty() && c.waiting == 0 && result_.finish_s[c.index] == 0) result_.finish_s[c.index] = now_s_;
    }
  }

  absl::Span<const StartedCall> queued_;
  const int capacity_;
  const std::function<double(int)>& step_s_;
  std::vector<Projected> calls_;
  size_t next_queued_ = 0;
  int running_ = 0, steps_ = 0;
  double now_s_ = 0;
  Projection result_;
};

}  // namespace

int RoomForANewCall(absl::Span<const StartedCall> calls, int capacity) {
  std::vector<Projected> projected;
  int running = 0;
  for (const StartedCall& c : calls) {
    projected.push_back({c.running_left, c.rows_waiting, c.iterations, 0});
    running += static_cast<int>(c.running_left.size());
  }
  return Room(projected, capacity, running);
}

std::vector<int> RowsEndIn(absl::Span<const StartedCall> calls) {
  std::vector<int> steps;
  for (const StartedCall& c : calls) steps.insert(steps.end(), c.running_left.begin(), c.running_left.end());
  std::sort(steps.begin(), steps.end());
  return steps;
}

Projection ProjectBatch(absl::Span<const StartedCall> started, absl::Span<const StartedCall> queued, int capacity,
                        const std::function<double(int rows)>& step_s, int hold_last_steps) {
  return Stepper(started, queued, capacity, step_s).Run(hold_last_steps);
}

}  // namespace equidiff::server
