// The process signals main() acts on (SIGINT and SIGTERM: shut down; SIGHUP: reload the weights),
// delivered to main() as values, whichever thread the kernel hands them to.
//
// Why not sigwait(): it only works when every thread blocks the signals, and some threads are
// started before main() can block anything: OpenBLAS starts its pool in a library constructor,
// with every signal open. A signal that arrives while main() is busy (reloading weights, or
// between two waits of the shutdown loop) then goes to such a thread, whose default action ends
// the process: three quick SIGHUPs, or Ctrl-C twice, killed the server. Here a handler catches
// the signal on whatever thread takes it and writes its number to a pipe that Next() reads.
#pragma once

#include <chrono>
#include <initializer_list>
#include <memory>
#include <optional>

#include "absl/status/statusor.h"

namespace equidiff::server {

class SignalInbox {
 public:
  // Installs the handler for `signals` and blocks them in the calling thread, so that threads
  // started after this (gRPC's, the scheduler's) inherit the block and are never interrupted; the
  // caller's thread takes them only inside Next(). One inbox per process.
  static absl::StatusOr<std::unique_ptr<SignalInbox>> Install(std::initializer_list<int> signals);
  ~SignalInbox();  // restores the signals' default actions

  SignalInbox(const SignalInbox&) = delete;
  SignalInbox& operator=(const SignalInbox&) = delete;

  // The next signal in the order they were caught (the kernel merges copies of one signal that
  // arrive before any is caught); std::nullopt once `timeout` passes without one. Waits forever
  // without a timeout.
  std::optional<int> Next(std::optional<std::chrono::milliseconds> timeout = std::nullopt);

 private:
  SignalInbox() = default;
};

}  // namespace equidiff::server
