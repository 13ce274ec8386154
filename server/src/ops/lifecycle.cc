#include "ops/lifecycle.h"

#include "spdlog/spdlog.h"

namespace equidiff::server {

const char* Lifecycle::Name(State state) {
  switch (state) {
    case State::kStarting: return "STARTING";
    case State::kServing: return "SERVING";
    case State::kLameDuck: return "LAME_DUCK";
    case State::kDraining: return "DRAINING";
    case State::kStopped: return "STOPPED";
  }
  return "?";
}

Lifecycle::State Lifecycle::state() const {
  std::lock_guard<std::mutex> l(mu_);
  return state_;
}

bool Lifecycle::MoveTo(State to, const char* why) {
  State from;
  {
    std::lock_guard<std::mutex> l(mu_);
    from = state_;
    if (static_cast<int>(to) <= static_cast<int>(from)) return false;
    state_ = to;
  }
  changed_.notify_all();
  if (why != nullptr && *why != '\0') spdlog::info("lifecycle: {} -> {} ({})", Name(from), Name(to), why);
  else spdlog::info("lifecycle: {} -> {}", Name(from), Name(to));
  return true;
}

bool Lifecycle::WaitOutLameDuck(std::chrono::milliseconds duration) {
  std::unique_lock<std::mutex> l(mu_);
  return changed_.wait_for(l, duration, [this] { return cut_short_; });
}

void Lifecycle::CutLameDuckShort() {
  {
    std::lock_guard<std::mutex> l(mu_);
    cut_short_ = true;
  }
  changed_.notify_all();
}

bool Lifecycle::WaitUntilAtLeast(State state, std::chrono::milliseconds timeout) const {
  std::unique_lock<std::mutex> l(mu_);
  return changed_.wait_for(l, timeout, [&] { return static_cast<int>(state_) >= static_cast<int>(state); });
}

}  // namespace equidiff::server
