// Admission on the manual clock: the estimates it keeps (step times, margin), the one formula it
// uses at arrival and at start, and that it never locks the server out. First the parts on
// their own, then the real Scheduler, whose steps "take" a simulated time (a hook advances the
// clock after each step) through idle gaps of seconds to hours, a stalled step, a burst after
// idle and alternating load and quiet. The randomized simulation of arrivals is in
// admission_simulation_test.cc.
#include <atomic>
#include <cmath>
#include <future>
#include <random>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "scheduling/admission_policy.h"
#include "scheduling/deadline_reserve.h"
#include "scheduling/scheduler.h"
#include "support/scheduler_work.h"
#include "support/test_scenes.h"

namespace equidiff::server {
namespace {

using ::testing::HasSubstr;
using namespace std::chrono_literals;

// --- StepTimes ----------------------------------------------------------------------------

TEST(StepTimesTest, IsUnknownUntilABucketHasEnoughSteps) {
  ManualClock clock;
  StepTimes t(clock);
  for (int i = 0; i < StepTimes::kMinSteps - 1; ++i) t.Observe(20, 0.002);
  EXPECT_FALSE(t.known());
  EXPECT_EQ(t.StepSeconds(20), 0);
  t.Observe(20, 0.002);
  EXPECT_TRUE(t.known());
  EXPECT_DOUBLE_EQ(t.StepSeconds(20), 0.002);
}

TEST(StepTimesTest, OutliersFewerThanHalfTheWindowDoNotMoveTheEstimate) {
  ManualClock clock;
  StepTimes t(clock);
  for (int i = 0; i < StepTimes::kWindow; ++i) t.Observe(20, 0.002);
  for (int i = 0; i < StepTimes::kWindow / 2 - 1; ++i) t.Observe(20, 5.0);  // a paused process, stalls
  EXPECT_DOUBLE_EQ(t.StepSeconds(20), 0.002);
}

TEST(StepTimesTest, AnyRunOfOutliersIsUndoneByHalfAWindowOfOrdinarySteps) {
  ManualClock clock;
  StepTimes t(clock);
  for (int i = 0; i < 1000; ++i) t.Observe(20, 1.0);  // a long throttled period
  EXPECT_DOUBLE_EQ(t.StepSeconds(20), 1.0);
  for (int i = 0; i < StepTimes::kWindow / 2 + 1; ++i) t.Observe(20, 0.002);
  EXPECT_DOUBLE_EQ(t.StepSeconds(20), 0.002);
}

TEST(StepTimesTest, AStaleBucketFallsBackToItsFloor) {
  ManualClock clock;
  StepTimes t(clock);
  for (int i = 0; i < StepTimes::kWindow; ++i) t.Observe(20, 0.002);
  for (int i = 0; i < StepTimes::kWindow; ++i) t.Observe(20, 0.050);  // slow for a while...
  EXPECT_DOUBLE_EQ(t.StepSeconds(20), 0.050);
  EXPECT_DOUBLE_EQ(t.UnloadedStepSeconds(20), 0.002);  // ...the floor is what it has shown it can do
  clock.Advance(StepTimes::kStaleAfter + 1ms);         // ...then no step refreshes it
  EXPECT_DOUBLE_EQ(t.StepSeconds(20), 0.002);
}

TEST(StepTimesTest, OtherBatchSizesBorrowConservatively) {
  ManualClock clock;
  StepTimes t(clock);
  for (int i = 0; i < StepTimes::kWindow; ++i) t.Observe(64, 0.004);  // bucket 33-64 rows
  EXPECT_DOUBLE_EQ(t.StepSeconds(2), 0.004);    // a smaller batch is no slower than a larger one
  EXPECT_DOUBLE_EQ(t.StepSeconds(256), 0.016);  // a larger one at most in proportion to its rows
  for (int i = 0; i < StepTimes::kWindow; ++i) t.Observe(2, 0.001);
  EXPECT_DOUBLE_EQ(t.StepSeconds(2), 0.001);
}

// --- EstimateMargin -----------------------------------------------------------------------

TEST(EstimateMarginTest, StartsAtTheInitialMarginThenFollowsTheRecentRatios) {
  ManualClock clock;
  EstimateMargin m(clock);
  for (int i = 0; i < EstimateMargin::kMinObservations - 1; ++i) m.Observe(1.4, 1.0);
  EXPECT_EQ(m.margin(), EstimateMargin::kInitial);  // too few calls to go by
  m.Observe(1.4, 1.0);
  EXPECT_NEAR(m.margin(), 1.4, 1e-12);
  // The 95th percentile: 5 slow calls in 100 are below it, 10 are not.
  EstimateMargin q(clock);
  for (int i = 0; i < 95; ++i) q.Observe(1.3, 1.0);
  for (int i = 0; i < 5; ++i) q.Observe(1.8, 1.0);
  EXPECT_NEAR(q.margin(), 1.3, 1e-12);
  for (int i = 0; i < 5; ++i) q.Observe(1.8, 1.0);
  EXPECT_NEAR(q.margin(), 1.8, 1e-12);
}

TEST(EstimateMarginTest, IsClampedForgetsOldCallsAndCanBeFixed) {
  ManualClock clock;
  EstimateMargin m(clock);
  for (int i = 0; i < EstimateMargin::kWindow; ++i) m.Observe(0.5, 1.0);  // estimates twice too long
  EXPECT_EQ(m.margin(), EstimateMargin::kMin);
  for (int i = 0; i < EstimateMargin::kWindow; ++i) m.Observe(3.0, 1.0);  // the old ratios leave the window
  EXPECT_EQ(m.margin(), EstimateMargin::kMax);
  m.Observe(1.0, 0.0);  // no estimate: ignored
  EXPECT_EQ(m.margin(), EstimateMargin::kMax);
  EstimateMargin fixed(clock, 1.4);
  for (int i = 0; i < 100; ++i) fixed.Observe(3.0, 1.0);
  EXPECT_EQ(fixed.margin(), 1.4);
}

// Calls slowed by a pause raise the margin for kMaxAge at most, though no call follows.
TEST(EstimateMarginTest, RatiosOlderThanTheMaxAgeAreForgotten) {
  ManualClock clock;
  EstimateMargin m(clock);
  for (int i = 0; i < EstimateMargin::kWindow; ++i) m.Observe(10.0, 1.0);
  EXPECT_EQ(m.margin(), EstimateMargin::kMax);
  clock.Advance(EstimateMargin::kMaxAge - 1ms);
  EXPECT_EQ(m.margin(), EstimateMargin::kMax);
  clock.Advance(2ms);
  EXPECT_EQ(m.margin(), EstimateMargin::kInitial);
}

// --- AdmissionPolicy ----------------------------------------------------------------------

std::shared_ptr<Work> CallOf(int rows, int iterations) {
  auto w = std::make_shared<Work>();
  w->request.targets.resize(1);
  w->request.samples = rows;
  w->schedule.timesteps.assign(iterations, 0);
  return w;
}

AdmissionOptions Options(int max_batch_rows = 64) { return {true, 0, 1, max_batch_rows}; }

// --- DeadlineReserve ------------------------------------------------------------------------

// 1 % of the timeout, plus the largest lead of the last minute, at most a tenth of the timeout;
// leads are forgotten after a minute, so a burst of slow arrivals holds calls back for a minute
// at most.
TEST(DeadlineReserveTest, IsAHundredthOfTheTimeoutPlusTheRecentLeadsCappedAtATenth) {
  ManualClock clock;
  DeadlineReserve r(clock);
  EXPECT_DOUBLE_EQ(r.SecondsFor(0.5), 0.005);
  EXPECT_DOUBLE_EQ(r.SecondsFor(0), 0);
  r.ObserveLead(-0.2);  // a cancel after our deadline says nothing about the client's
  r.ObserveLead(std::nan(""));
  EXPECT_DOUBLE_EQ(r.largest_lead_s(), 0);
  r.ObserveLead(0.003);
  clock.Advance(30s);
  r.ObserveLead(0.002);
  EXPECT_DOUBLE_EQ(r.SecondsFor(0.5), 0.008);
  EXPECT_DOUBLE_EQ(r.SecondsFor(0.02), 0.002);  // capped at a tenth of a 20 ms timeout
  clock.Advance(31s);                           // the 3 ms lead is past a minute old
  EXPECT_DOUBLE_EQ(r.SecondsFor(0.5), 0.007);
  clock.Advance(30s);
  EXPECT_DOUBLE_EQ(r.SecondsFor(0.5), 0.005);
  for (int i = 0; i < 1000; ++i) r.ObserveLead(10.0);  // however many, however large: a tenth
  EXPECT_DOUBLE_EQ(r.SecondsFor(0.5), 0.05);
}

// The reserve comes off the time left at arrival and at start, and the refusal says so; a lead
// seen (gRPC cancelled a call at the client's deadline) enlarges it.
TEST(AdmissionPolicyTest, TheReplyReserveComesOffTheTimeLeft) {
  ManualClock clock;
  AdmissionPolicy p(Options(64), clock);
  for (int i = 0; i < StepTimes::kWindow; ++i) p.ObserveStep(64, 0.004);
  p.ReportThread(0, 64, std::vector<int>(64, 1));  // busy: full, a row frees after one step
  auto w = CallOf(20, 10);
  w->accepted = clock.Now();
  // 1 step's wait + 10 steps of 64 rows: 44 ms x 1.25 margin = 55 ms.
  w->deadline = clock.Now() + 56ms;  // fits, less 0.56 ms kept back
  EXPECT_TRUE(p.Judge(*w, AdmissionPoint::Arrival(0)).ok());
  p.ObserveDeadlineLead(0.002);  // now 2.56 ms are kept back: 53.44 ms left
  const absl::Status refused = p.Judge(*w, AdmissionPoint::Arrival(0));
  EXPECT_EQ(refused.code(), absl::StatusCode::kDeadlineExceeded);
  EXPECT_THAT(refused.message(), HasSubstr("deadline in 56 ms (2.6 ms of it kept for the reply)"));
  const absl::Status at_start = p.Judge(*w, AdmissionPoint::Start(64, std::vector<int>(64, 1)));
  EXPECT_EQ(at_start.code(), absl::StatusCode::kDeadlineExceeded);
  EXPECT_THAT(at_start.message(), HasSubstr("(less 2.6 ms kept for the reply)"));
}

TEST(AdmissionPolicyTest, AdmitsEverythingUntilItHasMeasuredSteps) {
  ManualClock clock;
  AdmissionPolicy p(Options(), clock);
  auto w = CallOf(20, 200);
  w->deadline = clock.Now() + 1ns;
  EXPECT_TRUE(p.Judge(*w, AdmissionPoint::Arrival(0)).ok());
  EXPECT_EQ(w->estimate_s, 0);
}

// One formula: a request of three batch-fulls needs three waves of its iterations, whether it is
// judged on arrival or when a thread starts it (the two used to disagree).
TEST(AdmissionPolicyTest, ArrivalAndStartUseTheSameFormula) {
  ManualClock clock;
  AdmissionPolicy p(Options(64), clock);
  for (int i = 0; i < StepTimes::kWindow; ++i) p.ObserveStep(64, 0.004);
  const std::vector<int> rows_end_in(10, 5);  // busy, with room: 10 rows that end in 5 steps
  p.ReportThread(0, 10, rows_end_in);
  const auto arrival = p.Estimate(192, 20, AdmissionPoint::Arrival(0));
  const auto start = p.Estimate(192, 20, AdmissionPoint::Start(10, rows_end_in));
  ASSERT_TRUE(arrival && start);
  EXPECT_EQ(arrival->waves, 3);
  EXPECT_EQ(start->waves, 3);
  EXPECT_DOUBLE_EQ(arrival->total_s(), start->total_s());
  // Its first wave's last 10 rows wait the 5 steps until those rows end, then 3 waves of 20.
  EXPECT_DOUBLE_EQ(start->wait_s, 5 * 0.004);
  EXPECT_DOUBLE_EQ(start->total_s(), (5 + 3 * 20) * 0.004);
  auto w = CallOf(192, 20);
  w->accepted = clock.Now();
  w->deadline = clock.Now() + 250ms;  // 260 ms x 1.25 does not fit
  EXPECT_EQ(p.Judge(*w, AdmissionPoint::Arrival(0)).code(), absl::StatusCode::kDeadlineExceeded);
  const absl::Status at_start = p.Judge(*w, AdmissionPoint::Start(10, rows_end_in));
  EXPECT_EQ(at_start.code(), absl::StatusCode::kDeadlineExceeded);
  EXPECT_THAT(at_start.message(), HasSubstr("3 x 20 iterations at 4.00 ms/step of 64 rows"));
  EXPECT_THAT(at_start.message(), HasSubstr("not started"));
  EXPECT_NEAR(w->projected_s, 0.260, 1e-9);
}

// Rows beyond a batch's room start as rows end: those running now, or the call's own first rows
// after its iterations, whichever free the rows it needs first.
TEST(AdmissionPolicyTest, RowsBeyondTheRoomWaitForRowsToEnd) {
  EXPECT_EQ(StepsUntilRowsFree({3, 8, 50}, 0, 10, 20), 0);   // it fits
  EXPECT_EQ(StepsUntilRowsFree({3, 8, 50}, 2, 10, 20), 8);   // the two rows that end first
  EXPECT_EQ(StepsUntilRowsFree({50, 60}, 2, 10, 20), 20);    // its own first rows end sooner
  // Ten of its own, then two of theirs (its own second rows, ending at 40, are not counted: the
  // wait is an upper bound).
  EXPECT_EQ(StepsUntilRowsFree({50, 60}, 12, 10, 20), 60);
  EXPECT_EQ(StepsUntilRowsFree({}, 3, 0, 20), 0);            // nothing runs: nothing to wait for
  EXPECT_EQ(StepsUntilRowsFree({4}, 3, 0, 20), 12);          // more than one turnover of the batch

  // Through the policy: 60 of 64 rows run; 4 of them end in 2 steps, the rest in 100.
  ManualClock clock;
  AdmissionPolicy p(Options(64), clock);
  for (int i = 0; i < StepTimes::kWindow; ++i) p.ObserveStep(64, 0.004);
  std::vector<int> ends(56, 100);
  ends.insert(ends.begin(), 4, 2);
  p.ReportThread(0, 60, ends);
  const auto small = p.Estimate(4, 20, AdmissionPoint::Arrival(0));  // fits in the room
  const auto large = p.Estimate(12, 20, AdmissionPoint::Arrival(0));  // 8 rows beyond it
  ASSERT_TRUE(small && large);
  EXPECT_DOUBLE_EQ(small->wait_s, 0);
  // 4 of its 8 rows beyond the room start after 2 steps, the other 4 when its own first 4 end.
  EXPECT_DOUBLE_EQ(large->wait_s, 20 * 0.004);
  EXPECT_DOUBLE_EQ(large->total_s(), (20 + 20) * 0.004);
}

TEST(AdmissionPolicyTest, QueuedWorkAndFullBatchesAddTheirTime) {
  ManualClock clock;
  AdmissionPolicy p(Options(64), clock);
  for (int i = 0; i < StepTimes::kWindow; ++i) p.ObserveStep(64, 0.004);
  p.ReportThread(0, 64, std::vector<int>(64, 5));  // full: its first rows finish in 5 steps
  const auto e = p.Estimate(20, 20, AdmissionPoint::Arrival(64 * 40));
  ASSERT_TRUE(e);
  EXPECT_DOUBLE_EQ(e->wait_s, 5 * 0.004);
  EXPECT_DOUBLE_EQ(e->queue_s, 40 * 0.004);  // 2560 row-steps at 64 rows per 4 ms
  EXPECT_EQ(e->batch_rows, 64);
  EXPECT_FALSE(e->idle);
}

// Whatever happened before, an idle server admits a call whose deadline exceeds its unloaded time.
TEST(AdmissionPolicyTest, AnIdleServerIsJudgedOnItsUnloadedTimeWhateverCameBefore) {
  ManualClock clock;
  AdmissionPolicy p(Options(64), clock);
  for (int i = 0; i < StepTimes::kWindow; ++i) p.ObserveStep(20, 0.002);
  for (int i = 0; i < 1000; ++i) p.ObserveStep(20, 1.0);         // a long slow period...
  for (int i = 0; i < 300; ++i) p.ObserveCall(10.0, 1.0);      // ...in which every call ran late
  p.ReportThread(0, 0, {});
  auto w = CallOf(20, 10);
  w->accepted = clock.Now();
  w->deadline = clock.Now() + 21ms;  // unloaded: 10 x 2 ms
  EXPECT_TRUE(p.Judge(*w, AdmissionPoint::Arrival(0)).ok());
  EXPECT_TRUE(p.Judge(*w, AdmissionPoint::Start(0)).ok());
  // The same call on a busy server is judged on the recent steps and the margin.
  p.ReportThread(0, 20, {});
  EXPECT_EQ(p.Judge(*w, AdmissionPoint::Arrival(0)).code(), absl::StatusCode::kDeadlineExceeded);
}

// --- The Scheduler, its steps taking simulated time ----------------------------------------

using testing::Watch;
using testing::WorkFor;

class SimulatedStepsTest : public ::testing::Test {
 protected:
  static constexpr int kSamples = 2;
  static constexpr SamplerSpec kSampler{SamplerKind::kDdim, 10};

  void SetUp() override {
    engine_ = testing::LoadFixtureEngine();
    ASSERT_NE(engine_, nullptr);
    SchedulerOptions o;
    o.clock = &clock_;
    o.max_batch_rows = 64;
    o.compute_threads = 1;
    o.prefetch_contexts = false;
    o.after_step = [this](int rows) {
      clock_.Advance(StepCost(rows) + Clock::duration(stall_next_step_.exchange(0)));
    };
    scheduler_ = std::make_unique<Scheduler>(*engine_, o, &metrics_);
    for (int i = 0; i < 5; ++i) ASSERT_TRUE(Call(std::nullopt).ok());  // measured
  }
  // A step of `rows` rows takes 2 ms + 20 us per row.
  static Clock::duration StepCost(int rows) { return 2ms + rows * 20us; }
  static Clock::duration Unloaded() { return 10 * StepCost(kSamples); }
  // Runs one call with `deadline` (from now) to its end.
  absl::Status Call(std::optional<Clock::duration> deadline, int samples = kSamples) {
    auto w = WorkFor(gen_, samples, kSampler);
    if (deadline) w->deadline = clock_.Now() + *deadline;
    auto done = Watch(*w);
    if (auto s = scheduler_->Submit(w); !s.ok()) return s;
    return done.get();
  }
  // After each scenario: calls with three times their unloaded time are admitted and finish.
  void ExpectShortDeadlineCallsServed(const std::string& after) {
    for (int i = 0; i < 5; ++i) {
      const absl::Status s = Call(3 * Unloaded());
      EXPECT_TRUE(s.ok()) << after << ", call " << i << ": " << s;
    }
  }
  // `calls` requests at once, with deadlines far away; waits for all of them.
  void Burst(int calls, int samples) {
    std::vector<std::future<absl::Status>> done;
    for (int i = 0; i < calls; ++i) {
      auto w = WorkFor(gen_, samples, kSampler);
      w->deadline = clock_.Now() + 1h;
      done.push_back(Watch(*w));
      ASSERT_TRUE(scheduler_->Submit(w).ok());
    }
    for (auto& d : done) EXPECT_TRUE(d.get().ok());
  }

  std::unique_ptr<Engine> engine_;
  ManualClock clock_;
  Metrics metrics_;
  std::mt19937 gen_{11};
  std::atomic<Clock::rep> stall_next_step_{0};  // extra time the next step takes
  std::unique_ptr<Scheduler> scheduler_;
};

TEST_F(SimulatedStepsTest, IdleGapsOfSecondsToHoursDoNotLockShortDeadlinesOut) {
  for (Clock::duration gap : {Clock::duration(1s), Clock::duration(35s), Clock::duration(10min),
                              Clock::duration(3h)}) {
    clock_.Advance(gap);
    ExpectShortDeadlineCallsServed("after an idle gap of " + std::to_string(gap.count()) + " ns");
  }
}

TEST_F(SimulatedStepsTest, AStalledStepOfOneSecondIsForgotten) {
  stall_next_step_ = Clock::duration(1s).count();
  EXPECT_TRUE(Call(std::nullopt).ok());  // the call whose step stalled
  ExpectShortDeadlineCallsServed("after a stalled step");
  // Also with the stall amid load: a burst's step stalls, and the next calls are still served.
  stall_next_step_ = Clock::duration(1s).count();
  Burst(10, 8);
  ExpectShortDeadlineCallsServed("after a stalled step in a burst");
}

TEST_F(SimulatedStepsTest, ABurstAfterIdleIsServedAndSoAreShortDeadlinesAfterIt) {
  clock_.Advance(60s);
  Burst(30, 8);  // 240 rows for a 64-row batch: most of them queue
  ExpectShortDeadlineCallsServed("after a burst after idle");
}

TEST_F(SimulatedStepsTest, AlternatingLoadAndQuiet) {
  for (int cycle = 0; cycle < 4; ++cycle) {
    Burst(12, 16);
    clock_.Advance(cycle % 2 ? 20s : 500ms);
    ExpectShortDeadlineCallsServed("cycle " + std::to_string(cycle));
  }
}

}  // namespace
}  // namespace equidiff::server
