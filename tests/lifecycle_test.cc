// The server's lifecycle states alone (server/src/ops/lifecycle.h): forward only, skips allowed,
// the lame duck waits its time or less when cut short.
#include "ops/lifecycle.h"

#include <chrono>
#include <thread>

#include "gtest/gtest.h"

namespace equidiff::server {
namespace {

using namespace std::chrono_literals;
using State = Lifecycle::State;

TEST(LifecycleTest, MovesForwardOnlyAndMaySkip) {
  Lifecycle l;
  EXPECT_EQ(l.state(), State::kStarting);
  EXPECT_TRUE(l.MoveTo(State::kServing));
  EXPECT_FALSE(l.MoveTo(State::kServing));  // not twice
  EXPECT_FALSE(l.MoveTo(State::kStarting));  // never back
  EXPECT_TRUE(l.MoveTo(State::kDraining, "no lame duck"));  // LAME_DUCK skipped
  EXPECT_FALSE(l.MoveTo(State::kLameDuck));
  EXPECT_TRUE(l.MoveTo(State::kStopped));
  EXPECT_EQ(l.state(), State::kStopped);
}

TEST(LifecycleTest, NamesAreTheDocumentedOnes) {
  EXPECT_STREQ(Lifecycle::Name(State::kStarting), "STARTING");
  EXPECT_STREQ(Lifecycle::Name(State::kServing), "SERVING");
  EXPECT_STREQ(Lifecycle::Name(State::kLameDuck), "LAME_DUCK");
  EXPECT_STREQ(Lifecycle::Name(State::kDraining), "DRAINING");
  EXPECT_STREQ(Lifecycle::Name(State::kStopped), "STOPPED");
}

TEST(LifecycleTest, LameDuckWaitsItsTimeUnlessCutShort) {
  Lifecycle l;
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_FALSE(l.WaitOutLameDuck(50ms));
  EXPECT_GE(std::chrono::steady_clock::now() - t0, 50ms);
  std::thread cutter([&] { l.CutLameDuckShort(); });
  EXPECT_TRUE(l.WaitOutLameDuck(std::chrono::hours(1)));  // returns when cut, not after an hour
  cutter.join();
  EXPECT_TRUE(l.WaitOutLameDuck(std::chrono::hours(1)));  // a cut before the wait counts too
}

TEST(LifecycleTest, WaitUntilAtLeastSeesLaterStates) {
  Lifecycle l;
  EXPECT_FALSE(l.WaitUntilAtLeast(State::kServing, 0ms));
  std::thread mover([&] {
    l.MoveTo(State::kServing);
    l.MoveTo(State::kStopped);
  });
  EXPECT_TRUE(l.WaitUntilAtLeast(State::kDraining, std::chrono::hours(1)));
  mover.join();
  EXPECT_TRUE(l.WaitUntilAtLeast(State::kServing, 0ms));
}

}  // namespace
}  // namespace equidiff::server
