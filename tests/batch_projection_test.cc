// The batch projection admission estimates with (server/src/scheduling/batch_projection.h): the
// runner's rules stepped forward on given step times, checked on cases worked out by hand.
#include "scheduling/batch_projection.h"

#include "gtest/gtest.h"

namespace equidiff::server {
namespace {

constexpr double kStep = 0.001;  // every step 1 ms, whatever the batch
double Flat(int) { return kStep; }

StartedCall Running(int rows, int left, int iterations = 20) { return {std::vector<int>(rows, left), 0, iterations, {}}; }
StartedCall Queued(int rows, int iterations) { return {{}, rows, iterations, {}}; }

TEST(BatchProjectionTest, ACallAloneTakesItsIterations) {
  const Projection p = ProjectBatch({}, {Queued(10, 20)}, 64, Flat);
  ASSERT_EQ(p.finish_s.size(), 1u);
  EXPECT_DOUBLE_EQ(p.finish_s[0], 20 * kStep);
  EXPECT_EQ(p.steps, 20);
}

TEST(BatchProjectionTest, RowsBeyondTheCapacityRunWhenTheFirstEnd) {
  const Projection p = ProjectBatch({}, {Queued(100, 10)}, 64, Flat);  // 64, then 36
  EXPECT_DOUBLE_EQ(p.finish_s[0], 20 * kStep);
}

TEST(BatchProjectionTest, StepTimesFollowTheBatchSize) {
  // 2 rows ending in 5 steps beside a newcomer of 2 rows x 10: 5 steps of 4 rows, then 5 of 2.
  const Projection p = ProjectBatch({Running(2, 5)}, {Queued(2, 10)}, 64, [](int rows) { return rows * kStep; });
  EXPECT_DOUBLE_EQ(p.finish_s[0], 5 * 4 * kStep);
  EXPECT_DOUBLE_EQ(p.finish_s[1], 5 * 4 * kStep + 5 * 2 * kStep);
}

TEST(BatchProjectionTest, FreeRowsGoToTheCallWithTheFewestRunning) {
  // A started call holds 60 of 64 rows for 100 steps and waits for 40 more; a newcomer of 8 rows
  // (room: 4 free, less min(40, 64 / 3) waiting, is < 0) cannot start until rows free...
  StartedCall big = Running(60, 100, 100);
  big.rows_waiting = 40;
  const Projection blocked = ProjectBatch({big}, {Queued(8, 10)}, 64, Flat);
  // ...the 4 free rows go to the big call's waiting rows; at step 100 its 60 rows end: the newcomer
  // starts, and having the fewest rows running it gets its 8 rows at once.
  EXPECT_DOUBLE_EQ(blocked.last_start_s, 100 * kStep);
  EXPECT_DOUBLE_EQ(blocked.finish_s[1], 110 * kStep);
  // Without waiting rows there is room: it starts at once in the 4 free rows, and its other 4
  // rows start when its first ones end.
  const Projection room = ProjectBatch({Running(60, 100, 100)}, {Queued(8, 10)}, 64, Flat);
  EXPECT_DOUBLE_EQ(room.last_start_s, 0);
  EXPECT_DOUBLE_EQ(room.finish_s[1], 20 * kStep);
}

TEST(BatchProjectionTest, QueuedCallsStartInOrderWhileTheRoomLasts) {
  // A full batch ending in 5 steps; two queued calls of 64 rows: one starts at step 5, the next
  // at step 25 when its rows end; the last queued call starts at 45.
  const Projection p =
      ProjectBatch({Running(64, 5)}, {Queued(64, 20), Queued(64, 20), Queued(20, 20)}, 64, Flat);
  EXPECT_DOUBLE_EQ(p.finish_s[1], 25 * kStep);
  EXPECT_DOUBLE_EQ(p.finish_s[2], 45 * kStep);
  EXPECT_DOUBLE_EQ(p.last_start_s, 45 * kStep);
  EXPECT_DOUBLE_EQ(p.finish_s[3], 65 * kStep);
}

TEST(BatchProjectionTest, AHeldCallStartsAfterItsHoldOrWhenTheBatchRunsEmpty) {
  const Projection held = ProjectBatch({Running(10, 50)}, {Queued(10, 20)}, 64, Flat, /*hold_last_steps=*/30);
  EXPECT_DOUBLE_EQ(held.last_start_s, 30 * kStep);
  EXPECT_DOUBLE_EQ(held.finish_s[1], 50 * kStep);
  const Projection past_the_end = ProjectBatch({Running(10, 50)}, {Queued(10, 20)}, 64, Flat, 1000);
  EXPECT_DOUBLE_EQ(past_the_end.last_start_s, 50 * kStep);
  EXPECT_DOUBLE_EQ(past_the_end.finish_s[1], 70 * kStep);
}

TEST(BatchProjectionTest, RoomIsCountedAsTheRunnerCountsIt) {
  EXPECT_EQ(RoomForANewCall({}, 64), 64);
  EXPECT_EQ(RoomForANewCall({Running(60, 5)}, 64), 4);
  StartedCall waiting = Running(30, 5);
  waiting.rows_waiting = 100;  // counted up to a newcomer's share: 64 / 2
  EXPECT_EQ(RoomForANewCall({waiting}, 64), 64 - 30 - 32);
}

}  // namespace
}  // namespace equidiff::server
