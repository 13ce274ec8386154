// The server binary (EQUIDIFF_SERVER_BIN) as a child process on a loopback port the kernel
// picks, its stdout and stderr in an unlinked temporary file; killed (and continued first, in
// case a test stopped it) when the object goes.
#pragma once

#include <signal.h>
#include <sys/types.h>

#include <string>
#include <vector>

namespace equidiff::testing {

class ServerProcess {
 public:
  // `args` after the binary's name.
  explicit ServerProcess(const std::vector<std::string>& args);
  ~ServerProcess();
  ServerProcess(const ServerProcess&) = delete;
  ServerProcess& operator=(const ServerProcess&) = delete;

  std::string Output() const;
  // The gRPC port from its "listening on port N" line; 0 if that does not come within 60 s.
  int Port() const;
  pid_t pid() const { return pid_; }

 private:
  pid_t pid_ = -1;
  int out_fd_ = -1;
};

}  // namespace equidiff::testing
