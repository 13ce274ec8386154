// A randomized simulation of arrivals (seeded, thousands of calls, on the manual clock) against
// the real AdmissionPolicy, judged at arrival and at start as the scheduler does, over a
// simulated compute thread: a batch of kCapacity rows whose step costs 2 ms + 50 us a row, rows
// filled in arrival order; deadlines from 1x to 20x each call's unloaded time. It measures
// - admitted calls that expire (in the queue or during diffusion), and
// - calls refused that would have finished: for each refusal the simulation is forked, the
//   call admitted anyway and run to its end, and the time it would have taken, enlarged by the
//   margin the policy applied, is compared with its deadline.
// Neither is zero yet (docs/admission.md#what-it-does-not-promise-yet): a call admitted into a
// light batch is slowed when later calls join it, and the margin those slow calls teach then
// refuses some calls that would have fit. The test holds both below the rates measured when the
// estimate learnt that rows beyond a batch's room wait for rows to end (under 1 % and 4.5 % of
// calls; the largest seen were 0.9 % and 3.8 %), so a change that makes either worse fails.
#include <algorithm>
#include <cstdio>
#include <deque>
#include <random>

#include "gtest/gtest.h"
#include "scheduling/admission_policy.h"

namespace equidiff::server {
namespace {

using namespace std::chrono_literals;

constexpr int kCapacity = 64;

Clock::duration StepCost(int rows) { return 2ms + rows * 50us; }

struct SimCall {
  int rows = 0, iterations = 0;
  Clock::time_point arrival;
  std::shared_ptr<Work> work;  // what the policy judges (rows, iterations, deadline, estimate)
  int rows_added = 0, rows_done = 0;
};

// The compute thread: queue, batch, rows. Copyable, so a refusal can be replayed as an admission.
class SimThread {
 public:
  std::vector<SimCall> calls;
  std::deque<int> queue;   // call indices, arrival order
  std::vector<int> active; // started, not finished
  struct Row {
    int call, left;
  };
  std::vector<Row> rows;

  int committed_uncapped() const {
    int n = 0;
    for (int c : active) n += calls[c].rows - calls[c].rows_done;
    return n;
  }
  int committed() const { return std::min(committed_uncapped(), kCapacity); }
  std::vector<int> RowsEndIn() const {
    std::vector<int> steps;
    for (const Row& r : rows) steps.push_back(r.left);
    std::sort(steps.begin(), steps.end());
    return steps;
  }
  void FillRows() {
    for (int c : active)
      while (calls[c].rows_added < calls[c].rows && static_cast<int>(rows.size()) < kCapacity) {
        rows.push_back({c, calls[c].iterations});
        ++calls[c].rows_added;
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

// How long call `c` (appended to the queue at `now`) would take if admitted, everything ahead
// of it running too: the fork runs to its end with no further arrivals.
double WouldTakeSeconds(SimThread fork, int c, bool first_in_line, Clock::time_point now, Clock::time_point step_end) {
  if (first_in_line) fork.queue.push_front(c);
  else fork.queue.push_back(c);
  Clock::time_point t = std::max(now, step_end);
  while (true) {
    while (!fork.queue.empty() && fork.committed() < kCapacity) {
      fork.active.push_back(fork.queue.front());
      fork.queue.pop_front();
    }
    fork.FillRows();
    const int rows = static_cast<int>(fork.rows.size());
    t += StepCost(rows);
    for (int done : fork.Step())
      if (done == c) return std::chrono::duration<double>(t - now).count();
  }
}

struct Outcome {
  int calls = 0, admitted = 0, refused = 0, expired = 0, refused_but_would_have_finished = 0;
  double offered_load = 0;
};

Outcome Simulate(uint32_t seed, int n_calls, double load) {
  ManualClock clock;
  AdmissionPolicy policy({true, 0, 1, kCapacity}, clock);
  std::mt19937 gen(seed);
  const std::vector<int> rows_choice = {2, 8, 20, 40}, iters_choice = {10, 20, 200};
  std::discrete_distribution<int> iters_pick({0.4, 0.4, 0.2});
  const double mean_row_steps = 17.5 * (0.4 * 10 + 0.4 * 20 + 0.2 * 200);
  const double saturation = kCapacity / std::chrono::duration<double>(StepCost(kCapacity)).count();
  std::exponential_distribution<double> gap(load * saturation / mean_row_steps);
  std::uniform_real_distribution<double> log_factor(0, std::log(20.0));

  SimThread sim;
  Outcome out;
  out.offered_load = load;
  Clock::time_point next_arrival = clock.Now(), step_end = clock.Now();
  bool stepping = false;
  auto refused = [&](int c, const absl::Status& s, double margin, bool at_start) {
    ASSERT_EQ(s.code(), absl::StatusCode::kDeadlineExceeded) << s;
    ++out.refused;
    const Work& w = *sim.calls[c].work;
    const double left_s = std::chrono::duration<double>(*w.deadline - clock.Now()).count();
    if (WouldTakeSeconds(sim, c, at_start, clock.Now(), stepping ? step_end : clock.Now()) * margin <= left_s)
      ++out.refused_but_would_have_finished;
  };
  auto report = [&] { policy.ReportThread(0, sim.committed_uncapped(), sim.RowsEndIn()); };
  while (out.calls < n_calls || !sim.active.empty() || !sim.queue.empty()) {
    if (out.calls < n_calls && (!stepping || next_arrival < step_end)) {
      // An arrival, judged against the state the thread reported at its last step.
      clock.Advance(std::max(Clock::duration{}, next_arrival - clock.Now()));
      SimCall call;
      call.rows = rows_choice[gen() % rows_choice.size()];
      call.iterations = iters_choice[iters_pick(gen)];
      call.arrival = clock.Now();
      call.work = std::make_shared<Work>();
      call.work->request.targets.resize(1);
      call.work->request.samples = call.rows;
      call.work->schedule.timesteps.assign(call.iterations, 0);
      call.work->accepted = clock.Now();
      const double unloaded_s = call.iterations * std::chrono::duration<double>(StepCost(call.rows)).count();
      call.work->deadline = clock.Now() + std::chrono::duration_cast<Clock::duration>(
                                              std::chrono::duration<double>(unloaded_s * std::exp(log_factor(gen))));
      sim.calls.push_back(call);
      const int c = static_cast<int>(sim.calls.size()) - 1;
      ++out.calls;
      int64_t ahead = 0;
      for (int q : sim.queue) ahead += int64_t{sim.calls[q].rows} * sim.calls[q].iterations;
      const auto at = AdmissionPoint::Arrival(ahead);
      const auto e = policy.Estimate(call.rows, call.iterations, at);
      const double margin = e && e->idle ? 1.0 : policy.margin();
      if (auto s = policy.Judge(*sim.calls[c].work, at); !s.ok()) {
        refused(c, s, margin, false);
        sim.calls[c].work->deadline.reset();  // refused: out of the simulation
        sim.calls[c].rows_done = sim.calls[c].rows;
      } else {
        sim.queue.push_back(c);
      }
      next_arrival = clock.Now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(gap(gen)));
      if (stepping) continue;  // judged; it starts when the step ends
    } else if (stepping) {  // the running step ends
      clock.Advance(step_end - clock.Now());
      const int rows = static_cast<int>(sim.rows.size());
      policy.ObserveStep(rows, std::chrono::duration<double>(StepCost(rows)).count());
      for (int c : sim.Step()) {
        const Work& w = *sim.calls[c].work;
        if (clock.Now() > *w.deadline) ++out.expired;
        policy.ObserveCall(std::chrono::duration<double>(clock.Now() - w.accepted).count(), w.estimate_s);
      }
      stepping = false;
      report();
    }
    // Between steps: queued calls whose deadline passed leave; the rest start while rows are
    // free, each judged again at its start.
    for (auto it = sim.queue.begin(); it != sim.queue.end();)
      if (clock.Now() > *sim.calls[*it].work->deadline) {
        ++out.expired;
        it = sim.queue.erase(it);
      } else {
        ++it;
      }
    while (!sim.queue.empty() && sim.committed() < kCapacity) {
      const int c = sim.queue.front();
      sim.queue.pop_front();
      const std::vector<int> rows_end_in = sim.RowsEndIn();
      const auto at = AdmissionPoint::Start(sim.committed_uncapped(), rows_end_in);
      const auto e = policy.Estimate(sim.calls[c].rows, sim.calls[c].iterations, at);
      const double margin = e && e->idle ? 1.0 : policy.margin();
      if (auto s = policy.Judge(*sim.calls[c].work, at); !s.ok()) {
        refused(c, s, margin, true);
        continue;
      }
      ++out.admitted;
      sim.active.push_back(c);
    }
    sim.FillRows();
    report();
    if (!sim.rows.empty()) {
      stepping = true;
      step_end = clock.Now() + StepCost(static_cast<int>(sim.rows.size()));
    } else if (out.calls >= n_calls) {
      break;
    } else {
      // Idle until the next arrival: no step, nothing observed.
      stepping = false;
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
      EXPECT_LT(o.expired, 0.01 * o.calls);
      EXPECT_LT(o.refused_but_would_have_finished, 0.045 * o.calls);
      EXPECT_GT(o.admitted, 0.6 * o.calls);
    }
  }
}

}  // namespace
}  // namespace equidiff::server
