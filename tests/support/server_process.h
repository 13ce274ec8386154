// The server binary as a child process, for the tests that need a real equidiff_server: its
// stdout and stderr go to one unlinked temporary file (Output()), its gRPC port comes from its
// "listening on port N" line (Port()), and it is killed (continued first, in case a test stopped
// it) when the object goes. The binary is EQUIDIFF_SERVER_BIN, a compile definition of each test
// executable that compiles server_process.cc (tests/CMakeLists.txt).
//
// The child asks the kernel for SIGKILL when the thread that started it dies, so a test process
// that crashes or is killed never leaves a server running (and holding a port) behind it. That
// signal follows the starting *thread*: start servers from the test's own thread, not from a
// helper thread that ends before the test does.
#pragma once

#include <signal.h>
#include <sys/types.h>

#include <chrono>
#include <string>
#include <vector>

namespace equidiff::testing {

// What the child may use, set between fork and exec.
struct ProcessLimits {
  // RLIMIT_NOFILE (soft and hard) when > 0: to run the server out of descriptors.
  int max_files = 0;
};

class ServerProcess {
 public:
  // `args` after the binary's name. A fixed port is an argument like any other
  // ("--address=127.0.0.1:N"); Port() then checks that the server really listens there.
  explicit ServerProcess(std::vector<std::string> args, ProcessLimits limits = {});
  ~ServerProcess();
  ServerProcess(const ServerProcess&) = delete;
  ServerProcess& operator=(const ServerProcess&) = delete;

  // Everything it has written so far, stdout and stderr interleaved as written.
  std::string Output() const;
  bool Logged(const std::string& text) const { return Output().find(text) != std::string::npos; }
  // The gRPC port from its "listening on port N" line; 0 if it exits or `limit` passes first.
  int Port(std::chrono::milliseconds limit = std::chrono::seconds(60));
  // Sends `sig` unless it has already been reaped (its pid may belong to someone else then).
  void Signal(int sig) const;
  // Its exit status if it exits within `limit` (at once for 0), 128 + signo if a signal ended it;
  // -1 while it runs. Once it has exited, the same status again.
  int WaitExit(std::chrono::milliseconds limit);
  pid_t pid() const { return pid_; }

 private:
  pid_t pid_ = -1;
  int out_fd_ = -1;
  bool exited_ = false;
  int status_ = -1;
};

}  // namespace equidiff::testing
