// One compute thread's calls stepped forward on estimated step times, to tell when each would
// finish if no other call came: what admission estimates with, and how it keeps a newcomer from
// making an admitted call late (docs/admission.md#the-projection). It follows BatchRunner's rules:
// all rows step together, a step of n rows takes step_s(n), each free row goes to the started call
// with the fewest rows running (then the earliest started), and queued calls start in order, each
// once there is room for it (BatchRunner::room()). Pure functions.
#pragma once

#include <functional>
#include <optional>
#include <vector>

#include "absl/types/span.h"
#include "scheduling/clock.h"

namespace equidiff::server {

// What admission knows of one call on a compute thread, started or queued (BatchRunner and the
// scheduler's queue report them, in order).
struct StartedCall {
  std::vector<int> running_left;  // steps until each of its running rows ends (empty: queued)
  int rows_waiting = 0;           // rows not yet in the batch
  int iterations = 0;             // of its sampler: what a row that joins has to run
  std::optional<Clock::time_point> deadline;
};

// Rows a newly started call could have beside `calls` (BatchRunner::room()); it starts while > 0.
int RoomForANewCall(absl::Span<const StartedCall> calls, int capacity);

// Steps until each running row of `calls` ends, ascending.
std::vector<int> RowsEndIn(absl::Span<const StartedCall> calls);

struct Projection {
  std::vector<double> finish_s;  // seconds from now, `started` then `queued`, in order
  double last_start_s = 0;       // when the last queued call starts (0 without queued calls)
  int steps = 0;                 // until the batch ran empty
};

// `started` run in a batch of at most `capacity` rows; `queued` start in order, each once there is
// room, the last of them not before `hold_last_steps` steps have passed (or when the batch runs
// empty, if that comes first).
Projection ProjectBatch(absl::Span<const StartedCall> started, absl::Span<const StartedCall> queued, int capacity,
                        const std::function<double(int rows)>& step_s, int hold_last_steps = 0);

}  // namespace equidiff::server
