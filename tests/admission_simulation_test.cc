// A randomized simulation of arrivals (seeded, thousands of calls, on the manual clock) against
// the real AdmissionPolicy, judged at arrival and at start as the scheduler does, over a
// simulated compute thread that follows BatchRunner's rules: a batch of kCapacity rows whose step
// costs 2 ms + 50 us a row, free rows to the started call with the fewest rows running, calls
// taken from the queue in arrival order while the room lasts (BatchRunner::room(), each taking
// its rows from it), a call the policy holds back (starting would make an admitted call late)
// left at the head of the queue, and the head judged even while there is no room. Deadlines
// are 1x to 20x each call's unloaded time. It measures
// - admitted calls that expire (in the queue or during diffusion), and
// - calls refused that would have finished: for each refusal the simulation is forked twice,
//   without the call and with it admitted anyway, and run to its end with no further arrivals
//   (starting queued calls by the same rule, on the exact step costs); the refusal was wrong if
//   the call would have finished in time (enlarged by the margin the policy applied) and every
//   call that finished in time without it still would.
// Neither is zero yet (docs/admission.md#what-it-does-not-promise-yet); the test holds both to
// the rates measured when admission began to project calls on the batch (with some room), so a
// change that makes either clearly worse fails.
#include <algorithm>
#include <cstdio>
#include <deque>
#include <map>
#include <random>

#include "gtest/gtest.h"
#include "scheduling/admission_policy.h"
#include "scheduling/batch_projection.h"

namespace equidiff::server {
namespace {

using namespace std::chrono_literals;

constexpr int kCapacity = 64;

Clock::duration StepCost(int rows) { return 2ms + rows * 50us; }
double StepCostSeconds(int rows) { return std::chrono::duration<double>(StepCost(rows)).count(); }
double Seconds(Clock::duration d) { return std::chrono::duration<double>(d).count(); }

struct SimCall {
  int rows = 0, iterations = 0;
  std::shared_ptr<Work> work;  // what the policy judges (rows, iterations, deadline, estimate)
  int rows_added = 0, rows_done = 0;
};

// The compute thread: queue, started calls, batch rows. Copyable, so that a refusal can be
// replayed as an admission.
class SimThread {
 public:
  std::vector<SimCall> calls;
  std::deque<int> queue;    // call indices, arrival order
  std::vector<int> active;  // started, not finished, in start order
  struct Row {
    int call, left;
  };
  std::vector<Row> rows;

  int Running(int c) const {
    return static_cast<int>(std::count_if(rows.begin(), rows.end(), [c](const Row& r) { return r.call == c; }));
  }
  std::vector<StartedCall> Started() const {
    std::vector<StartedCall> started;
    for (int c : active) {
      StartedCall s{{}, calls[c].rows - calls[c].rows_added, calls[c].iterations, calls[c].work->deadline};
      for (const Row& r : rows)
        if (r.call == c) s.running_left.push_back(r.left);
      started.push_back(std::move(s));
    }
    return started;
  }
  // Each free row to the started call with the fewest rows running (then the earliest started).
  void FillRows() {
    while (static_cast<int>(rows.size()) < kCapacity) {
      int next = -1, next_running = 0;
      for (int c : active) {
        if (calls[c].rows_added == calls[c].rows) continue;
        const int running = Running(c);
        if (next < 0 || running < next_running) next = c, next_running = running;
      }
      if (next < 0) return;
      rows.push_back({next, calls[next].iterations});
      ++calls[next].rows_added;
    }
  }
  // One step; returns the calls it finished.
  std::vector<int> Step() {
    std::vector<int> finished;
    for (Row& r : rows) --r.left;
    for (auto it = rows.begin(); it != rows.end();) {
      if (it->left > 0) {
        ++it;
        continue;
      }
      if (++calls[it->call].rows_done == calls[it->call].rows) finished.push_back(it->call);
      it = rows.erase(it);
    }
    for (int c : finished) active.erase(std::find(active.begin(), active.end(), c));
    return finished;
  }
};

// Whether call `c` starting now would make a started call late that is on time without it: the
// policy's rule (AdmissionPolicy::Project) on the exact step costs.
bool StartingMakesACallLate(const SimThread& sim, int c, Clock::time_point now, double margin) {
  const std::vector<StartedCall> started = sim.Started();
  const std::vector<StartedCall> newcomer = {{{}, sim.calls[c].rows, sim.calls[c].iterations, std::nullopt}};
  const auto before = ProjectBatch(started, {}, kCapacity, StepCostSeconds).finish_s;
  const auto after = ProjectBatch(started, newcomer, kCapacity, StepCostSeconds).finish_s;
  for (size_t i = 0; i < started.size(); ++i) {
    if (!started[i].deadline) continue;
    const double left_s = Seconds(*started[i].deadline - now);
    if (before[i] <= left_s && after[i] > before[i] * (1 + 1e-9) && after[i] * margin > left_s) return true;
  }
  return false;
}

// When each call of the fork finishes, run from `now` with no further arrivals (the running step,
// if any, ends at `step_end`).
std::map<int, Clock::time_point> RunToEnd(SimThread fork, Clock::time_point now, bool stepping,
                                          Clock::time_point step_end, double margin) {
  std::map<int, Clock::time_point> finished;
  Clock::time_point t = now;
  if (stepping) {
    t = step_end;
    for (int done : fork.Step()) finished[done] = t;
  }
  while (true) {
    for (int room = RoomForANewCall(fork.Started(), kCapacity);
         !fork.queue.empty() && room > 0 && !StartingMakesACallLate(fork, fork.queue.front(), t, margin);) {
      room -= fork.calls[fork.queue.front()].rows;
      fork.active.push_back(fork.queue.front());
      fork.queue.pop_front();
    }
    fork.FillRows();
    if (fork.rows.empty()) return finished;  // a call still queued here never starts: not finished
    t += StepCost(static_cast<int>(fork.rows.size()));
    for (int done : fork.Step()) finished[done] = t;
  }
}

struct Outcome {
  int calls = 0, admitted = 0, refused = 0, expired = 0, refused_but_would_have_finished = 0;
};

// A call of `rows` rows and `iterations` steps, arriving now, with a deadline of `factor` times
// its unloaded time.
SimCall NewCall(const ManualClock& clock, int rows, int iterations, double factor) {
  SimCall call;
  call.rows = rows;
  call.iterations = iterations;
  call.work = std::make_shared<Work>();
  call.work->request.targets.resize(1);
  call.work->request.samples = rows;
  call.work->schedule.timesteps.assign(iterations, 0);
  call.work->accepted = clock.Now();
  const double unloaded_s = iterations * StepCostSeconds(rows);
  call.work->deadline =
      clock.Now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(unloaded_s * factor));
  return call;
}

Outcome Simulate(uint32_t seed, int n_calls, double load) {
  ManualClock clock;
  AdmissionPolicy policy({true, 0, 1, kCapacity}, clock);
  std::mt19937 gen(seed);
  const std::vector<int> rows_choice = {2, 8, 20, 40}, iters_choice = {10, 20, 200};
  std::discrete_distribution<int> iters_pick({0.4, 0.4, 0.2});
  const double mean_row_steps = 17.5 * (0.4 * 10 + 0.4 * 20 + 0.2 * 200);
  const double saturation = kCapacity / StepCostSeconds(kCapacity);
  std::exponential_distribution<double> gap(load * saturation / mean_row_steps);
  std::uniform_real_distribution<double> log_factor(0, std::log(20.0));

  SimThread sim;
  Outcome out;
  Clock::time_point next_arrival = clock.Now(), step_end = clock.Now();
  bool stepping = false;
  // A refusal: was it wrong? Forks with and without the call (at the queue's head if refused at
  // its start, at its tail if on arrival).
  auto judge_refusal = [&](int c, double margin, bool at_start) {
    ++out.refused;
    SimThread with = sim;
    if (at_start) with.queue.push_front(c);
    else with.queue.push_back(c);
    const auto without_c = RunToEnd(sim, clock.Now(), stepping, step_end, margin);
    const auto with_c = RunToEnd(with, clock.Now(), stepping, step_end, margin);
    const Work& w = *sim.calls[c].work;
    const auto it = with_c.find(c);
    if (it == with_c.end() || Seconds(it->second - clock.Now()) * margin > Seconds(*w.deadline - clock.Now())) return;
    for (const auto& [k, end] : without_c)
      if (end <= *sim.calls[k].work->deadline && with_c.at(k) > *sim.calls[k].work->deadline) return;
    ++out.refused_but_would_have_finished;
  };
  auto margin_for = [&](int c, const AdmissionPoint& at) {
    const auto e = policy.Estimate(sim.calls[c].rows, sim.calls[c].iterations, at);
    return e && e->idle ? 1.0 : policy.margin();
  };
  auto report = [&] { policy.ReportThread(0, sim.Started()); };
  while (out.calls < n_calls || !sim.active.empty() || !sim.queue.empty()) {
    if (out.calls < n_calls && (!stepping || next_arrival < step_end)) {
      // An arrival, judged against the state the thread reported at its last step.
      clock.Advance(std::max(Clock::duration{}, next_arrival - clock.Now()));
      const int rows = rows_choice[gen() % rows_choice.size()];
      const int iterations = iters_choice[iters_pick(gen)];
      sim.calls.push_back(NewCall(clock, rows, iterations, std::exp(log_factor(gen))));
      const int c = static_cast<int>(sim.calls.size()) - 1;
      ++out.calls;
      std::vector<StartedCall> queued;
      for (int q : sim.queue)
        queued.push_back({{}, sim.calls[q].rows, sim.calls[q].iterations, sim.calls[q].work->deadline});
      const auto at = AdmissionPoint::Arrival(queued);
      const double margin = margin_for(c, at);
      if (auto s = policy.Judge(*sim.calls[c].work, at); !s.ok()) {
        EXPECT_EQ(s.code(), absl::StatusCode::kDeadlineExceeded) << s;
        judge_refusal(c, margin, false);
        sim.calls[c].rows_done = sim.calls[c].rows;  // refused: out of the simulation
      } else {
        sim.queue.push_back(c);
      }
      next_arrival = clock.Now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(gap(gen)));
      if (stepping) continue;  // judged; it starts when the step ends
    } else if (stepping) {  // the running step ends
      clock.Advance(step_end - clock.Now());
      const int rows = static_cast<int>(sim.rows.size());
      policy.ObserveStep(rows, StepCostSeconds(rows));
      for (int c : sim.Step()) {
        const Work& w = *sim.calls[c].work;
        if (clock.Now() > *w.deadline) ++out.expired;
        policy.ObserveCall(Seconds(clock.Now() - w.accepted), w.estimate_s);
      }
      stepping = false;
      report();
    }
    // Between steps: queued calls whose deadline passed leave; the rest are taken in order while
    // the room lasts, each judged again at its start; one held back stays at the head. Without
    // room the head is judged all the same, to be refused once it can no longer finish in time.
    for (auto it = sim.queue.begin(); it != sim.queue.end();)
      if (clock.Now() > *sim.calls[*it].work->deadline) {
        ++out.expired;
        it = sim.queue.erase(it);
      } else {
        ++it;
      }
    for (int room = RoomForANewCall(sim.Started(), kCapacity), judged_without_room = 0; !sim.queue.empty();) {
      if (room <= 0 && judged_without_room++ > 0) break;
      const int c = sim.queue.front();
      const std::vector<StartedCall> started = sim.Started();
      const auto at = AdmissionPoint::Start(started);
      const double margin = margin_for(c, at);
      bool must_wait = false;
      if (auto s = policy.Judge(*sim.calls[c].work, at, &must_wait); !s.ok()) {
        EXPECT_EQ(s.code(), absl::StatusCode::kDeadlineExceeded) << s;
        sim.queue.pop_front();
        judge_refusal(c, margin, true);
        continue;
      }
      if (must_wait || room <= 0) break;
      sim.queue.pop_front();
      room -= sim.calls[c].rows;
      ++out.admitted;
      sim.active.push_back(c);
    }
    sim.FillRows();
    report();
    if (!sim.rows.empty()) {
      stepping = true;
      step_end = clock.Now() + StepCost(static_cast<int>(sim.rows.size()));
    } else if (out.calls >= n_calls && sim.queue.empty()) {
      break;
    } else {
      stepping = false;  // idle until the next arrival: no step, nothing observed
    }
  }
  return out;
}

TEST(AdmissionSimulationTest, BelowSaturationFewAdmittedCallsExpireAndFewFinishableCallsAreRefused) {
  for (uint32_t seed : {1u, 2u, 3u}) {
    for (double load : {0.3, 0.6, 0.85}) {
      const Outcome o = Simulate(seed, 3000, load);
      std::printf("seed %u, load %.2f: %d admitted, %d refused, %d expired, %d refused that would have finished\n",
                  seed, load, o.admitted, o.refused, o.expired, o.refused_but_would_have_finished);
      SCOPED_TRACE("seed " + std::to_string(seed) + ", load " + std::to_string(load));
      EXPECT_EQ(o.calls, 3000);
      // Measured when the projection landed: at most 5 and 25 of 3000 (docs/admission.md).
      EXPECT_LE(o.expired, 0.003 * o.calls);
      EXPECT_LE(o.refused_but_would_have_finished, 0.012 * o.calls);
      EXPECT_GT(o.admitted, 0.6 * o.calls);
    }
  }
}

}  // namespace
}  // namespace equidiff::server
