// The scheduler on its own (no gRPC), on a manual clock: deadlines in the queue and during
// diffusion, and the idle thread's queue delay, are tested by moving time forward, not by
// sleeping. Results still equal the offline engine's bit for bit.
#include <sched.h>

#include <filesystem>
#include <fstream>
#include <functional>
#include <future>
#include <sstream>
#include <thread>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "scheduling/batch_runner.h"
#include "scheduling/scheduler.h"
#include "ops/thread_priority.h"
#include "support/scheduler_work.h"
#include "support/test_scenes.h"
#include "support/thread_slices.h"

namespace equidiff::server {
namespace {

using ::testing::HasSubstr;
using namespace std::chrono_literals;

using testing::Watch;
using testing::WorkFor;

class SchedulerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    engine_ = testing::LoadFixtureEngine();
    ASSERT_NE(engine_, nullptr);
  }
  std::unique_ptr<Scheduler> Make(SchedulerOptions o) {
    o.clock = &clock_;
    return std::make_unique<Scheduler>(*engine_, o, &metrics_);
  }
  // A scheduler with one compute thread and one step helper (the encoding thread makes three)
  // that has run one request to completion.
  std::unique_ptr<Scheduler> RanOneRequest(SchedulerOptions o) {
    o.compute_threads = 1;
    o.step_threads = 2;
    auto scheduler = Make(o);
    auto w = WorkFor(testing::RandomScene(gen_, 2), 2, {SamplerKind::kDdim, 10});
    auto done = Watch(*w);
    EXPECT_TRUE(scheduler->Submit(w).ok());
    EXPECT_TRUE(done.get().ok());  // the compute thread and its helper have run a request
    return scheduler;
  }
  std::unique_ptr<Engine> engine_;
  ManualClock clock_;
  Metrics metrics_;
  std::mt19937 gen_{3};
};

TEST_F(SchedulerTest, DeadlineExpiresInTheQueueAsTheClockMoves) {
  SchedulerOptions o;
  o.max_queue_delay_ms = 1000;  // the idle thread holds the request that long on this clock
  auto scheduler = Make(o);
  auto queued = WorkFor(testing::RandomScene(gen_, 2), 2, {});
  queued->deadline = clock_.Now() + 100ms;
  auto queued_done = Watch(*queued);
  ASSERT_TRUE(scheduler->Submit(queued).ok());
  EXPECT_EQ(queued_done.wait_for(50ms), std::future_status::timeout);  // no time has passed
  clock_.Advance(1100ms);
  const absl::Status q = queued_done.get();
  EXPECT_EQ(q.code(), absl::StatusCode::kDeadlineExceeded);
  EXPECT_THAT(std::string(q.message()), HasSubstr("while queued"));
}

TEST_F(SchedulerTest, DeadlineExpiresDuringDiffusionAsTheClockMoves) {
  SchedulerOptions o;
  o.max_batch_rows = 1;  // 1000 DDPM rows one at a time: runs far longer than this test
  o.max_queue_delay_ms = 0;
  auto scheduler = Make(o);
  auto running = WorkFor(testing::RandomScene(gen_, 2), 1000, {});
  running->deadline = clock_.Now() + 500ms;
  auto running_done = Watch(*running);
  ASSERT_TRUE(scheduler->Submit(running).ok());
  EXPECT_EQ(running_done.wait_for(50ms), std::future_status::timeout);
  clock_.Advance(400ms);
  EXPECT_EQ(running_done.wait_for(50ms), std::future_status::timeout);  // 100 ms still left
  clock_.Advance(200ms);
  const absl::Status r = running_done.get();
  EXPECT_EQ(r.code(), absl::StatusCode::kDeadlineExceeded);
  EXPECT_THAT(std::string(r.message()), HasSubstr("during diffusion"));
  EXPECT_GT(running->rows_done, 0);
  EXPECT_LT(running->rows_done, 1000);
}

TEST_F(SchedulerTest, IdleThreadWaitsTheQueueDelayThenStartsBothRequestsInOneStep) {
  SchedulerOptions o;
  o.max_queue_delay_ms = 1000;
  auto scheduler = Make(o);
  const SamplerSpec ddim{SamplerKind::kDdim, 5};
  const Scene sa = testing::RandomScene(gen_, 2), sb = testing::RandomScene(gen_, 3);
  auto a = WorkFor(sa, 3, ddim), b = WorkFor(sb, 4, ddim);
  auto a_done = Watch(*a), b_done = Watch(*b);
  ASSERT_TRUE(scheduler->Submit(a).ok());
  clock_.Advance(10ms);
  ASSERT_TRUE(scheduler->Submit(b).ok());
  // Until the delay runs out on the scheduler's clock, nothing starts.
  EXPECT_EQ(a_done.wait_for(50ms), std::future_status::timeout);
  clock_.Advance(1000ms);
  ASSERT_TRUE(a_done.get().ok());
  ASSERT_TRUE(b_done.get().ok());
  EXPECT_DOUBLE_EQ(a->queue_ms, 1000 + 10);  // waited the whole delay, counted from its arrival
  EXPECT_DOUBLE_EQ(b->queue_ms, 1000);
  EXPECT_EQ(a->diffusion_start, b->diffusion_start);  // admitted together
  // Batched together, each still gets its offline result bit for bit.
  for (auto [w, s] : {std::pair{a.get(), &sa}, std::pair{b.get(), &sb}}) {
    auto want = engine_->Run({{*s, w->request.samples, 7, ddim}});
    ASSERT_TRUE(want.ok());
    for (int i = 0; i < w->request.samples; ++i)
      for (size_t t = 0; t < want->at(0).samples[i].size(); ++t) {
        ASSERT_EQ(w->samples[0][i][t].x, (*want)[0].samples[i][t].x);
        ASSERT_EQ(w->samples[0][i][t].y, (*want)[0].samples[i][t].y);
      }
  }
}

TEST_F(SchedulerTest, DrainWaitsOnTheSchedulersClock) {
  SchedulerOptions o;
  o.max_batch_rows = 1;
  o.max_queue_delay_ms = 0;
  auto scheduler = Make(o);
  auto w = WorkFor(testing::RandomScene(gen_, 2), 1000, {});
  auto done = Watch(*w);
  ASSERT_TRUE(scheduler->Submit(w).ok());
  auto drained = std::async(std::launch::async, [&] { return scheduler->Drain(clock_.Now() + 1s); });
  EXPECT_EQ(drained.wait_for(50ms), std::future_status::timeout);  // the grace period has not passed
  clock_.Advance(2s);
  EXPECT_FALSE(drained.get());
  EXPECT_EQ(done.get().code(), absl::StatusCode::kUnavailable);
  EXPECT_EQ(scheduler->Submit(WorkFor(testing::RandomScene(gen_, 1), 1, {})).code(), absl::StatusCode::kUnavailable);
}

TEST_F(SchedulerTest, QueueIsBoundedByWorkNotRequestCount) {
  SchedulerOptions o;
  o.max_queue_delay_ms = 1000;  // the idle thread holds what arrives: the queue fills
  o.max_queue_work = 1000;      // row-steps
  auto scheduler = Make(o);
  auto a = WorkFor(testing::RandomScene(gen_, 2), 4, {});  // 4 DDPM rows x 200 = 800 row-steps
  auto a_done = Watch(*a);
  ASSERT_TRUE(scheduler->Submit(a).ok());
  const absl::Status full = scheduler->Submit(WorkFor(testing::RandomScene(gen_, 2), 4, {}));
  EXPECT_EQ(full.code(), absl::StatusCode::kResourceExhausted);
  EXPECT_THAT(std::string(full.message()),
              HasSubstr("800 row-steps waiting and this request needs 800 (--max_queue_work=1000)"));
  auto small = WorkFor(testing::RandomScene(gen_, 2), 4, {SamplerKind::kDdim, 20});  // 80 row-steps still fit
  auto small_done = Watch(*small);
  EXPECT_TRUE(scheduler->Submit(small).ok());
  clock_.Advance(1000ms);
  EXPECT_TRUE(a_done.get().ok());
  EXPECT_TRUE(small_done.get().ok());
}

}  // namespace
}  // namespace equidiff::server

namespace equidiff::server {
namespace {

// True if `w` gets encoded within `wait` (polled): read under the encoding's own lock.
bool EncodedWithin(Work& w, std::chrono::milliseconds wait) {
  const auto until = std::chrono::steady_clock::now() + wait;
  while (true) {
    {
      absl::MutexLock l(&w.encoding.mu);
      if (w.encoding.done) return true;
    }
    if (std::chrono::steady_clock::now() > until) return false;
    std::this_thread::sleep_for(2ms);
  }
}

// A reply is built on the completion thread, not the compute thread: while A's on_done is held
// (as a slow reply build would hold it), the compute thread steps B to its end (its samples are
// counted on the compute thread when it finishes), and the replies then arrive in order.
TEST_F(SchedulerTest, ComputeThreadKeepsSteppingWhileAReplyIsBuilt) {
  SchedulerOptions o;
  o.max_queue_delay_ms = 0;
  std::atomic<int> steps{0};
  std::atomic<std::thread::id> compute{};
  o.after_step = [&](int) {
    compute = std::this_thread::get_id();
    ++steps;
  };
  auto scheduler = Make(o);
  auto a = WorkFor(gen_, 2, {SamplerKind::kDdim, 5});
  auto b = WorkFor(gen_, 3, {SamplerKind::kDdim, 5});
  std::promise<std::thread::id> a_entered;
  std::promise<void> release_a;
  std::shared_future<void> released = release_a.get_future().share();
  a->on_done = [&](const absl::Status& s, Work&) {
    EXPECT_TRUE(s.ok()) << s;
    a_entered.set_value(std::this_thread::get_id());
    released.wait();
  };
  auto done_b = Watch(*b);
  ASSERT_TRUE(scheduler->Submit(a).ok());
  const std::thread::id completion = a_entered.get_future().get();
  const int steps_before_b = steps;
  ASSERT_TRUE(scheduler->Submit(b).ok());
  bool b_computed = false;  // B's 3 samples counted while A's reply is still held
  for (int i = 0; i < 5000 && !b_computed; ++i) {
    b_computed = metrics_.Render().find("equidiff_samples_total 5\n") != std::string::npos;
    if (!b_computed) std::this_thread::sleep_for(1ms);
  }
  EXPECT_TRUE(b_computed) << "the compute thread did not finish B while A's reply was held";
  EXPECT_GE(steps - steps_before_b, 5);
  EXPECT_NE(completion, compute.load());
  EXPECT_EQ(done_b.wait_for(0ms), std::future_status::timeout) << "B's reply came before A's";
  release_a.set_value();
  EXPECT_TRUE(done_b.get().ok());
}

// Request B waits in the queue while A (a stream filling the whole batch) runs. With prefetch
// on, B is encoded during A's diffusion, off the compute thread, which a hook after A's first
// step (on the compute thread, which it holds) observes; with it off, B is encoded only when it
// starts. Both give the same samples, bit for bit.
TEST_F(SchedulerTest, QueuedRequestIsEncodedWhileTheBatchStepsWithTheSameResults) {
  const Scene scene_a = testing::RandomScene(gen_, 3), scene_b = testing::RandomScene(gen_, 6);
  auto run = [&](bool prefetch, bool* b_encoded_while_a_ran) {
    auto a = WorkFor(scene_a, 4, {SamplerKind::kDdim, 10});
    auto b = WorkFor(scene_b, 4, {SamplerKind::kDdim, 10});
    a->request.snapshot_every = 1;
    a->on_snapshot = [](const Work&, int, int, const Work::States&) {};
    *b_encoded_while_a_ran = false;
    SchedulerOptions o;
    o.max_batch_rows = 4;
    o.max_queue_delay_ms = 0;
    o.prefetch_contexts = prefetch;
    o.after_step = [&, b, steps = 0](int) mutable {
      if (++steps == 1) *b_encoded_while_a_ran = EncodedWithin(*b, prefetch ? 5000ms : 200ms);
    };
    auto scheduler = Make(o);
    auto done_a = Watch(*a), done_b = Watch(*b);
    EXPECT_TRUE(scheduler->Submit(a).ok());
    EXPECT_TRUE(scheduler->Submit(b).ok());
    EXPECT_TRUE(done_a.get().ok());
    EXPECT_TRUE(done_b.get().ok());
    return std::pair(a->samples, b->samples);
  };
  bool prefetched = false, inline_encoded_early = true;
  const auto with = run(true, &prefetched);
  EXPECT_TRUE(prefetched);
  EXPECT_THAT(metrics_.Render(), HasSubstr("equidiff_contexts_prefetched_total "));
  EXPECT_THAT(metrics_.Render(), ::testing::Not(HasSubstr("equidiff_contexts_prefetched_total 0\n")));
  const auto without = run(false, &inline_encoded_early);
  EXPECT_FALSE(inline_encoded_early);
  ASSERT_EQ(with.second.size(), 1u);
  auto same = [](const std::vector<Point>& p, const std::vector<Point>& q) {
    if (p.size() != q.size() || p.empty()) return false;
    for (size_t t = 0; t < p.size(); ++t)
      if (p[t].x != q[t].x || p[t].y != q[t].y) return false;
    return true;
  };
  for (int s = 0; s < 4; ++s) {
    EXPECT_TRUE(same(with.first[0][s], without.first[0][s])) << "A, sample " << s;
    EXPECT_TRUE(same(with.second[0][s], without.second[0][s])) << "B, sample " << s;
  }
}

// One field of every thread's /proc/self/task/*/stat (19: nice, 41: scheduling policy), one
// value per thread.
std::vector<int> ThreadStatField(int wanted) {
  std::vector<int> out;
  for (const auto& task : std::filesystem::directory_iterator("/proc/self/task")) {
    std::ifstream f(task.path() / "stat");
    std::string stat((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
    const size_t paren = stat.rfind(')');  // the name may hold spaces; fields follow it
    if (paren == std::string::npos) continue;
    std::istringstream fields(stat.substr(paren + 2));
    std::string field;
    for (int i = 3; i <= wanted && fields >> field; ++i)
      if (i == wanted) out.push_back(std::stoi(field));
  }
  return out;
}
std::vector<int> ThreadNiceValues() { return ThreadStatField(19); }
long ThreadsUnderIdlePolicy() {
  const auto all = ThreadStatField(41);
  return static_cast<long>(std::count(all.begin(), all.end(), SCHED_IDLE));
}

// The compute thread, the step helper it shares its batch with and the encoding thread run at
// the lowered priority; the calling thread does not.
// The encoding thread changes its own priority when it starts, which may be after the request
// ran: waits up to 5 s for `count` to reach `want`, and returns the last count.
long AwaitCount(const std::function<long()>& count, long want) {
  const auto give_up = std::chrono::steady_clock::now() + 5s;
  while (count() < want && std::chrono::steady_clock::now() < give_up) std::this_thread::sleep_for(1ms);
  return count();
}

TEST_F(SchedulerTest, ComputeStepAndEncodingThreadsRunAtTheLoweredPriority) {
  const int base = ThisThreadNice();
  const auto count_at = [base]() -> long {
    const auto all = ThreadNiceValues();
    return std::count(all.begin(), all.end(), base + 7);
  };
  const long before = count_at();
  SchedulerOptions o;
  o.compute_nice = 7;
  auto scheduler = RanOneRequest(o);
  EXPECT_EQ(AwaitCount(count_at, before + 3) - before, 3) << "compute + step helper + encoding";
  EXPECT_EQ(ThisThreadNice(), base);
  EXPECT_FALSE(LowerThisThreadPriority(20).ok());
  EXPECT_FALSE(LowerThisThreadPriority(-1).ok());
}

// With the idle policy the same three threads run under SCHED_IDLE, and only they: the
// calling thread (standing in for gRPC's) keeps the normal policy, so it preempts them. Idle
// threads still run when nothing else wants the core, so the request completes.
TEST_F(SchedulerTest, WithTheIdlePolicyComputeStepAndEncodingThreadsRunUnderSchedIdle) {
  const long before = ThreadsUnderIdlePolicy();
  SchedulerOptions o;
  o.compute_idle_policy = true;
  auto scheduler = RanOneRequest(o);
  EXPECT_EQ(AwaitCount(ThreadsUnderIdlePolicy, before + 3) - before, 3) << "compute + step helper + encoding";
  EXPECT_FALSE(ThisThreadHasIdlePolicy());
  scheduler.reset();
  EXPECT_EQ(ThreadsUnderIdlePolicy(), before) << "the threads are gone with the scheduler";
}

// The server's main thread asks for a short slice that gRPC's threads inherit (main.cc); the
// compute thread, its step helper and the encoding thread go back to the kernel's default, so
// that a gRPC thread that wakes preempts them. Here the test thread stands in for main.
TEST_F(SchedulerTest, ComputeStepAndEncodingThreadsLeaveTheShortSliceOfTheThreadThatMadeThem) {
  const int kernel_default = ThisThreadSliceMicros();
  ASSERT_TRUE(RequestThisThreadSlice(150).ok());
  if (ThisThreadSliceMicros() != 150) {
    ASSERT_TRUE(RequestThisThreadSlice(0).ok());
    GTEST_SKIP() << "this kernel has no per-thread slices (EEVDF custom slices: Linux 6.12+)";
  }
  const auto at_default = [kernel_default] {
    return testing::CountThreadsOnSlice(testing::ThreadSlicesNanos(getpid()), kernel_default * 1000L);
  };
  const long before = at_default();
  auto scheduler = RanOneRequest(SchedulerOptions{});
  EXPECT_EQ(AwaitCount(at_default, before + 3) - before, 3) << "compute + step helper + encoding";
  EXPECT_EQ(ThisThreadSliceMicros(), 150);
  EXPECT_FALSE(RequestThisThreadSlice(99).ok());
  EXPECT_FALSE(RequestThisThreadSlice(100'001).ok());
  scheduler.reset();
  ASSERT_TRUE(RequestThisThreadSlice(0).ok());
  EXPECT_EQ(ThisThreadSliceMicros(), kernel_default);
}

}  // namespace
}  // namespace equidiff::server
