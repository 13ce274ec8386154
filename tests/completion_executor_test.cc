// The completion thread (server/src/scheduling/completion_executor.h): tasks run in the order
// posted, off the posting thread; Stop runs what is still posted before it returns; a Post after
// Stop runs on the caller's thread. Also run under ThreadSanitizer (scripts/test.sh).
#include "scheduling/completion_executor.h"

#include <atomic>
#include <future>
#include <thread>
#include <vector>

#include "gtest/gtest.h"

namespace equidiff::server {
namespace {

TEST(CompletionExecutorTest, RunsTasksInOrderOffThePostingThread) {
  CompletionExecutor executor;
  std::vector<int> order;  // written by the executor's thread only, read after Stop
  std::atomic<int> on_poster{0};
  const auto poster = std::this_thread::get_id();
  for (int i = 0; i < 1000; ++i)
    executor.Post([&, i] {
      order.push_back(i);
      if (std::this_thread::get_id() == poster) ++on_poster;
    });
  executor.Stop();
  ASSERT_EQ(order.size(), 1000u);
  for (int i = 0; i < 1000; ++i) EXPECT_EQ(order[i], i);
  EXPECT_EQ(on_poster.load(), 0);
  EXPECT_EQ(executor.pending(), 0);
}

TEST(CompletionExecutorTest, PostsFromManyThreadsAllRunAndEachThreadsStayInOrder) {
  CompletionExecutor executor;
  constexpr int kThreads = 4, kEach = 500;
  std::vector<std::vector<int>> seen(kThreads);
  std::vector<std::thread> posters;
  for (int t = 0; t < kThreads; ++t)
    posters.emplace_back([&, t] {
      for (int i = 0; i < kEach; ++i) executor.Post([&, t, i] { seen[t].push_back(i); });
    });
  for (auto& p : posters) p.join();
  executor.Stop();
  for (int t = 0; t < kThreads; ++t) {
    ASSERT_EQ(seen[t].size(), static_cast<size_t>(kEach)) << "thread " << t;
    for (int i = 0; i < kEach; ++i) EXPECT_EQ(seen[t][i], i);
  }
}

TEST(CompletionExecutorTest, StopRunsWhatIsPostedThenLaterPostsRunInline) {
  CompletionExecutor executor;
  std::promise<void> release;
  std::shared_future<void> released = release.get_future().share();
  std::promise<void> started;
  executor.Post([&] {
    started.set_value();
    released.wait();  // holds the thread, so the next two wait in the queue
  });
  std::atomic<int> ran{0};
  executor.Post([&] { ++ran; });
  executor.Post([&] { ++ran; });
  started.get_future().wait();
  EXPECT_EQ(executor.pending(), 2);
  std::thread stopper([&] { executor.Stop(); });
  release.set_value();
  stopper.join();
  EXPECT_EQ(ran.load(), 2);  // Stop returned only after the queued tasks ran
  const auto caller = std::this_thread::get_id();
  std::thread::id ran_on;
  executor.Post([&] { ran_on = std::this_thread::get_id(); });
  EXPECT_EQ(ran_on, caller);
  executor.Stop();  // idempotent
}

}  // namespace
}  // namespace equidiff::server
