// "host:port" listen addresses, parsed and bound by the server itself (not by gRPC or httplib)
// so that a bad address or a port already taken is a clear start-up error before anything
// reports SERVING, and so that no second process can share the port (no SO_REUSEPORT).
#pragma once

#include <string>

#include "absl/status/statusor.h"

namespace equidiff::server {

struct HostPort {
  std::string host;  // "0.0.0.0", "127.0.0.1", "::", "localhost", ...
  int port = 0;      // 0: the kernel picks a free port
};

// Accepts HOST:PORT and [IPV6]:PORT with PORT in 0..65535; `flag` names the flag in errors.
absl::StatusOr<HostPort> ParseHostPort(const std::string& address, const std::string& flag);

// A listening TCP socket (SO_REUSEADDR only, close-on-exec, non-blocking) bound to `address`.
// The caller owns the descriptor. Errors name the flag and the address.
absl::StatusOr<int> BindListener(const HostPort& address, const std::string& flag);

// The port a bound socket listens on (the kernel's choice when port 0 was asked for).
int BoundPort(int fd);

}  // namespace equidiff::server
