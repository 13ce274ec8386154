// Admission on the manual clock: the estimates it keeps (step times, margin), the one formula it
// uses at arrival and at start, and that it never locks the server out. First the parts on
// their own, then the real Scheduler, whose steps "take" a simulated time (a hook advances the
// clock after each step) through idle gaps of seconds to hours, a stalled step, a burst after
// idle and alternating load and quiet. The randomized simulation of arrivals is in
// admission_simulation_test.cc.
#include <atomic>
#include <future>
#include <random>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "scheduling/admission_policy.h"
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

TEST(AdmissionPolicyTest, AdmitsEverythingUntilItHasMeasuredSteps) {
  ManualClock clock;
  AdmissionPolicy p(Options(), clock);
  auto w = CallOf(20, 200);
  w->deadline = clock.Now() + 1ns;
  EXPECT_TRUE(p.Judge(*w, AdmissionPoint::Arrival()).ok());
  EXPECT_EQ(w->estimate_s, 0);
}

// One estimate: a request of three batch-fulls joining a busy batch is projected on that batch,
// whether it is judged on arrival or when a thread starts it (the two used to disagree).
TEST(AdmissionPolicyTest, ArrivalAndStartUseTheSameEstimate) {
  ManualClock clock;
  AdmissionPolicy p(Options(64), clock);
  for (int i = 0; i < StepTimes::kWindow; ++i) p.ObserveStep(64, 0.004);
  // Busy, with room: one started call of 10 rows that end in 5 steps.
  const std::vector<StartedCall> started = {{std::vector<int>(10, 5), 0, 20, std::nullopt}};
  p.ReportThread(0, started);
  const auto arrival = p.Estimate(192, 20, AdmissionPoint::Arrival());
  const auto start = p.Estimate(192, 20, AdmissionPoint::Start(started));
  ASSERT_TRUE(arrival && start);
  EXPECT_DOUBLE_EQ(arrival->total_s(), start->total_s());
  // 54 rows now, 10 more when those 10 end at step 5, and so on: its last rows end at step 65.
  EXPECT_DOUBLE_EQ(start->total_s(), 65 * 0.004);
  EXPECT_EQ(start->start_s, 0);
  EXPECT_FALSE(start->held);
  auto w = CallOf(192, 20);
  w->accepted = clock.Now();
  w->deadline = clock.Now() + 250ms;  // 260 ms x 1.25 does not fit
  EXPECT_EQ(p.Judge(*w, AdmissionPoint::Arrival()).code(), absl::StatusCode::kDeadlineExceeded);
  const absl::Status at_start = p.Judge(*w, AdmissionPoint::Start(started));
  EXPECT_EQ(at_start.code(), absl::StatusCode::kDeadlineExceeded);
  EXPECT_THAT(at_start.message(), HasSubstr("starts in 0 ms, then 20 iterations; projected on its compute thread's batch"));
  EXPECT_THAT(at_start.message(), HasSubstr("not started"));
  EXPECT_NEAR(w->projected_s, 0.260, 1e-9);
}

// Rows beyond a batch's room start as rows end: those running now, or the call's own first rows.
TEST(AdmissionPolicyTest, RowsBeyondTheRoomWaitForRowsToEnd) {
  ManualClock clock;
  AdmissionPolicy p(Options(64), clock);
  for (int i = 0; i < StepTimes::kWindow; ++i) p.ObserveStep(64, 0.004);
  // 60 of 64 rows run; 4 of them end in 2 steps, the rest in 100.
  std::vector<int> ends(56, 100);
  ends.insert(ends.begin(), 4, 2);
  p.ReportThread(0, {{ends, 0, 100, std::nullopt}});
  const auto small = p.Estimate(4, 20, AdmissionPoint::Arrival());   // fits in the room
  const auto large = p.Estimate(12, 20, AdmissionPoint::Arrival());  // 8 rows beyond it
  ASSERT_TRUE(small && large);
  EXPECT_DOUBLE_EQ(small->total_s(), 20 * 0.004);
  // 4 of its 8 rows beyond the room start after 2 steps, the other 4 when its own first 4 end.
  EXPECT_DOUBLE_EQ(large->total_s(), (20 + 20) * 0.004);
}

// Queued calls ahead start before it, in order, each once there is room.
TEST(AdmissionPolicyTest, QueuedCallsAheadStartFirst) {
  ManualClock clock;
  AdmissionPolicy p(Options(64), clock);
  for (int i = 0; i < StepTimes::kWindow; ++i) p.ObserveStep(64, 0.004);
  p.ReportThread(0, {{std::vector<int>(64, 5), 0, 20, std::nullopt}});  // full: its rows end in 5 steps
  // Two queued calls of 64 rows x 20 steps ahead: they run at steps 5-25 and 25-45.
  const std::vector<StartedCall> queued(2, StartedCall{{}, 64, 20, std::nullopt});
  const auto e = p.Estimate(20, 20, AdmissionPoint::Arrival(queued));
  ASSERT_TRUE(e);
  EXPECT_EQ(e->queued_ahead, 2);
  EXPECT_DOUBLE_EQ(e->start_s, 45 * 0.004);
  EXPECT_DOUBLE_EQ(e->total_s(), 65 * 0.004);
  EXPECT_FALSE(e->idle);
}

// A newcomer never joins where it would make an admitted call late: it is held back until it
// may start, and its estimate includes the wait.
TEST(AdmissionPolicyTest, ANewcomerIsHeldBackRatherThanMakeAnAdmittedCallLate) {
  ManualClock clock;
  AdmissionPolicy p(Options(64), clock);
  // 2 ms a step alone, 4 ms beside 64 rows (interpolated in between).
  for (int i = 0; i < StepTimes::kWindow; ++i) p.ObserveStep(1, 0.002), p.ObserveStep(64, 0.004);
  const double step32_s = 0.002 + 0.002 * 31 / 63;  // 32 rows: between the two measured sizes
  // One started call: 32 rows, 100 steps left (298 ms alone), 425 ms to its deadline. A newcomer
  // of 32 rows x 50 steps makes each step they share 4 ms: sharing k steps, the started call
  // finishes in 298 ms + k x 1.016 ms, within 425 ms / 1.25 for k <= 40.
  const std::vector<StartedCall> started = {{std::vector<int>(32, 100), 0, 100, clock.Now() + 425ms}};
  p.ReportThread(0, started);
  auto w = CallOf(32, 50);
  w->accepted = clock.Now();
  w->deadline = clock.Now() + 10s;
  bool must_wait = false;
  EXPECT_TRUE(p.Judge(*w, AdmissionPoint::Start(started), &must_wait).ok());
  EXPECT_TRUE(must_wait) << "starting at once makes the started call late";
  const auto e = p.Estimate(32, 50, AdmissionPoint::Start(started));
  ASSERT_TRUE(e);
  EXPECT_TRUE(e->held);
  // Held back 60 steps, so that they share the started call's last 40.
  EXPECT_NEAR(e->start_s, 60 * step32_s, 1e-9);
  EXPECT_NEAR(e->total_s(), 70 * step32_s + 40 * 0.004, 1e-9);
  const auto arrival = p.Estimate(32, 50, AdmissionPoint::Arrival());
  ASSERT_TRUE(arrival);
  EXPECT_TRUE(arrival->held);
  EXPECT_DOUBLE_EQ(arrival->total_s(), e->total_s());
  // With a deadline too short for that wait, it is refused instead.
  w->deadline = clock.Now() + 300ms;
  EXPECT_EQ(p.Judge(*w, AdmissionPoint::Start(started), &must_wait).code(), absl::StatusCode::kDeadlineExceeded);
  // A started call without a deadline is not protected: it starts at once.
  const std::vector<StartedCall> no_deadline = {{std::vector<int>(32, 100), 0, 100, std::nullopt}};
  w->deadline = clock.Now() + 10s;
  EXPECT_TRUE(p.Judge(*w, AdmissionPoint::Start(no_deadline), &must_wait).ok());
  EXPECT_FALSE(must_wait);
}

// Whatever happened before, an idle server admits a call whose deadline exceeds its unloaded time.
TEST(AdmissionPolicyTest, AnIdleServerIsJudgedOnItsUnloadedTimeWhateverCameBefore) {
  ManualClock clock;
  AdmissionPolicy p(Options(64), clock);
  for (int i = 0; i < StepTimes::kWindow; ++i) p.ObserveStep(20, 0.002);
  for (int i = 0; i < 1000; ++i) p.ObserveStep(20, 1.0);         // a long slow period...
  for (int i = 0; i < 300; ++i) p.ObserveCall(10.0, 1.0);      // ...in which every call ran late
  p.ReportThread(0, {});
  auto w = CallOf(20, 10);
  w->accepted = clock.Now();
  w->deadline = clock.Now() + 21ms;  // unloaded: 10 x 2 ms
  EXPECT_TRUE(p.Judge(*w, AdmissionPoint::Arrival()).ok());
  EXPECT_TRUE(p.Judge(*w, AdmissionPoint::Start({})).ok());
  // The same call on a busy server is judged on the recent steps and the margin.
  p.ReportThread(0, {{std::vector<int>(1, 5), 0, 10, std::nullopt}});
  EXPECT_EQ(p.Judge(*w, AdmissionPoint::Arrival()).code(), absl::StatusCode::kDeadlineExceeded);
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
