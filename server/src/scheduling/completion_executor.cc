#include "scheduling/completion_executor.h"

#include <utility>

namespace equidiff::server {

CompletionExecutor::CompletionExecutor() : thread_([this] { Loop(); }) {}

CompletionExecutor::~CompletionExecutor() { Stop(); }

void CompletionExecutor::Post(std::function<void()> task) {
  {
    std::lock_guard<std::mutex> l(mu_);
    if (!stopped_) {
      tasks_.push_back(std::move(task));
      posted_.notify_one();
      return;
    }
  }
  task();  // after Stop (a scheduler tearing down): nothing is left to hand it to
}

void CompletionExecutor::Stop() {
  {
    std::lock_guard<std::mutex> l(mu_);
    if (stopping_) return;
    stopping_ = true;
    posted_.notify_one();
  }
  thread_.join();
}

int CompletionExecutor::pending() const {
  std::lock_guard<std::mutex> l(mu_);
  return static_cast<int>(tasks_.size());
}

void CompletionExecutor::Loop() {
  for (;;) {
    std::function<void()> task;
    {
      std::unique_lock<std::mutex> l(mu_);
      posted_.wait(l, [this] { return stopping_ || !tasks_.empty(); });
      if (tasks_.empty()) {  // stopping, and everything posted has run
        stopped_ = true;
        return;
      }
      task = std::move(tasks_.front());
      tasks_.pop_front();
    }
    task();
  }
}

}  // namespace equidiff::server
