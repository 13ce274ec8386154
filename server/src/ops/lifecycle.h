// The server's states from start to exit, one way only, each transition logged:
//
//   STARTING ──Start() done──▶ SERVING ──SIGTERM / SIGINT──▶ LAME_DUCK ──--lame_duck_seconds──▶ DRAINING ──▶ STOPPED
//                                 │                     (or a second signal)       ▲   calls done, or
//                                 └──────────── --lame_duck_seconds 0 ─────────────┘   --drain_seconds over
//
//   SERVING    health SERVING (gRPC health service and /healthz), connections and calls admitted.
//   LAME_DUCK  health NOT_SERVING at once, so readiness probes and load balancers move traffic
//              away, but connections and calls are still admitted and served as before.
//   DRAINING   no new connection (the listening socket is closed) and GOAWAY on the open ones, so
//              clients send their next calls elsewhere; running calls may finish until the drain
//              deadline, what is left then is cancelled. With --lame_duck_seconds 0 new calls are
//              refused with UNAVAILABLE instead (health still answers, NOT_SERVING).
//   STOPPED    the compute threads and the HTTP endpoint are stopped; main() returns 0.
//
// The class only keeps the state and times the lame duck; InferenceServer::Shutdown does what
// each state means. It knows nothing of gRPC, so tests/lifecycle_test.cc runs it alone.
#pragma once

#include <chrono>
#include <condition_variable>
#include <mutex>

namespace equidiff::server {

class Lifecycle {
 public:
  enum class State { kStarting, kServing, kLameDuck, kDraining, kStopped };
  static const char* Name(State state);  // "STARTING", "SERVING", "LAME_DUCK", "DRAINING", "STOPPED"

  State state() const;
  // Moves on to `to`, which must come later in the order above (states may be skipped, never
  // revisited); logs "lifecycle: FROM -> TO (why)". Returns false, changing nothing, otherwise.
  bool MoveTo(State to, const char* why = "");
  // Waits in LAME_DUCK for `duration`, or less if CutLameDuckShort() is called (before or
  // during the wait). Returns true if it was cut short.
  bool WaitOutLameDuck(std::chrono::milliseconds duration);
  void CutLameDuckShort();
  // Waits until the state is `state` or later; false if `timeout` passes first.
  bool WaitUntilAtLeast(State state, std::chrono::milliseconds timeout) const;

 private:
  mutable std::mutex mu_;
  mutable std::condition_variable changed_;
  State state_ = State::kStarting;
  bool cut_short_ = false;
};

}  // namespace equidiff::server
