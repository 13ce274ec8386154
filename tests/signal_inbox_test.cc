// The server's signal inbox (server/src/ops/signal_inbox.h): signals reach main() as values
// whichever thread the kernel gives them to, a thread that was started before the inbox with every
// signal open (as OpenBLAS's pool is) included; without the inbox such a thread takes the
// signal's default action and ends the process.
#include "ops/signal_inbox.h"

#include <signal.h>
#include <unistd.h>

#include <chrono>
#include <condition_variable>
#include <mutex>
#include <thread>
#include <vector>

#include "gtest/gtest.h"

namespace {

using equidiff::server::SignalInbox;
using namespace std::chrono_literals;

// A thread with every signal open that waits until told to end, as a library's pool does.
class ForeignThread {
 public:
  ForeignThread() {
    sigset_t none;
    sigemptyset(&none);
    pthread_sigmask(SIG_SETMASK, &none, nullptr);
    thread_ = std::thread([this] {
      std::unique_lock lock(mu_);
      cv_.wait(lock, [this] { return done_; });
    });
  }
  ~ForeignThread() {
    {
      std::lock_guard lock(mu_);
      done_ = true;
    }
    cv_.notify_all();
    thread_.join();
  }

 private:
  std::mutex mu_;
  std::condition_variable cv_;
  bool done_ = false;
  std::thread thread_;
};

TEST(SignalInboxTest, SignalsTakenByAnEarlierThreadStillReachNext) {
  ForeignThread pool;  // started before the inbox: the signals stay open on it
  auto inbox = SignalInbox::Install({SIGHUP, SIGTERM});
  ASSERT_TRUE(inbox.ok()) << inbox.status();
  // Sent while this thread is not in Next(): only the foreign thread can take them.
  for (int i = 0; i < 3; ++i) ASSERT_EQ(kill(getpid(), SIGHUP), 0);
  ASSERT_EQ(kill(getpid(), SIGTERM), 0);
  std::vector<int> got;
  while (got.empty() || got.back() != SIGTERM) {
    auto sig = (*inbox)->Next(10s);
    ASSERT_TRUE(sig.has_value()) << "no SIGTERM within 10 s; got " << got.size() << " signals";
    got.push_back(*sig);
  }
  // Copies of SIGHUP sent before the first is caught merge; at least one arrives, before SIGTERM.
  ASSERT_GE(got.size(), 2u);
  for (size_t i = 0; i + 1 < got.size(); ++i) EXPECT_EQ(got[i], SIGHUP) << "signal " << i;
}

TEST(SignalInboxTest, NextTakesThemItselfWhenNoOtherThreadCan) {
  auto inbox = SignalInbox::Install({SIGINT});
  ASSERT_TRUE(inbox.ok()) << inbox.status();
  ASSERT_EQ(kill(getpid(), SIGINT), 0);  // pending: the only thread blocks it outside Next()
  EXPECT_EQ((*inbox)->Next(10s), SIGINT);
  ASSERT_EQ(kill(getpid(), SIGINT), 0);
  EXPECT_EQ((*inbox)->Next(), SIGINT);  // waits without a timeout as well
}

TEST(SignalInboxTest, NextReturnsNothingOnceTheTimeoutPasses) {
  auto inbox = SignalInbox::Install({SIGHUP});
  ASSERT_TRUE(inbox.ok()) << inbox.status();
  const auto start = std::chrono::steady_clock::now();
  EXPECT_EQ((*inbox)->Next(30ms), std::nullopt);
  EXPECT_GE(std::chrono::steady_clock::now() - start, 30ms);
}

TEST(SignalInboxTest, OnlyOneInboxAtATime) {
  auto first = SignalInbox::Install({SIGHUP});
  ASSERT_TRUE(first.ok()) << first.status();
  auto second = SignalInbox::Install({SIGHUP});
  EXPECT_EQ(second.status().code(), absl::StatusCode::kFailedPrecondition);
  first->reset();
  EXPECT_TRUE(SignalInbox::Install({SIGHUP}).ok()) << "the first inbox's end frees the place";
}

}  // namespace
