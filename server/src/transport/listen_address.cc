#include "transport/listen_address.h"

#include <netdb.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"

namespace equidiff::server {

absl::StatusOr<HostPort> ParseHostPort(const std::string& address, const std::string& flag) {
  const auto bad = [&](const std::string& why) {
    return absl::InvalidArgumentError(absl::StrCat(flag, " '", address, "': ", why, " (expected HOST:PORT)"));
  };
  const size_t colon = address.rfind(':');
  if (colon == std::string::npos) return bad("no ':PORT'");
  HostPort out;
  out.host = address.substr(0, colon);
  if (out.host.size() >= 2 && out.host.front() == '[' && out.host.back() == ']')
    out.host = out.host.substr(1, out.host.size() - 2);
  if (out.host.empty()) return bad("no host");
  const std::string port = address.substr(colon + 1);
  if (!absl::SimpleAtoi(port, &out.port) || out.port < 0 || out.port > 65535 ||
      port.find_first_not_of("0123456789") != std::string::npos)
    return bad(absl::StrCat("port '", port, "' is not a number in 0..65535"));
  return out;
}

namespace {

absl::StatusOr<int> BindOne(const HostPort& address, const std::string& where);

}  // namespace

// "0.0.0.0" means every interface; as gRPC's own listener did, that includes IPv6 (one
// dual-stack socket on "::") where the kernel has IPv6, and plain IPv4 where it has not.
absl::StatusOr<int> BindListener(const HostPort& address, const std::string& flag) {
  const std::string where = absl::StrCat(flag, " ", address.host, ":", address.port);
  if (address.host == "0.0.0.0") {
    auto dual = BindOne({"::", address.port}, where);
    // A taken port is an answer; no IPv6 in this kernel is not: then IPv4 alone.
    if (dual.ok() || absl::StrContains(dual.status().message(), "in use")) return dual;
  }
  return BindOne(address, where);
}

namespace {

absl::StatusOr<int> BindOne(const HostPort& address, const std::string& where) {
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  hints.ai_flags = AI_PASSIVE | AI_NUMERICSERV;
  addrinfo* found = nullptr;
  const std::string port = std::to_string(address.port);
  if (int rc = getaddrinfo(address.host.c_str(), port.c_str(), &hints, &found); rc != 0)
    return absl::InvalidArgumentError(absl::StrCat(where, ": cannot resolve the host: ", gai_strerror(rc)));
  std::string last_error = "no address";
  int fd = -1;
  for (addrinfo* ai = found; ai != nullptr && fd < 0; ai = ai->ai_next) {
    fd = socket(ai->ai_family, ai->ai_socktype | SOCK_CLOEXEC | SOCK_NONBLOCK, ai->ai_protocol);
    if (fd < 0) {
      last_error = std::strerror(errno);
      continue;
    }
    // SO_REUSEADDR lets a restarted server bind while old connections sit in TIME_WAIT; it
    // does not let two listeners share the port. SO_REUSEPORT would, so it stays off.
    const int yes = 1, no = 0;
    setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof(yes));
    if (ai->ai_family == AF_INET6) setsockopt(fd, IPPROTO_IPV6, IPV6_V6ONLY, &no, sizeof(no));
    if (bind(fd, ai->ai_addr, ai->ai_addrlen) != 0 || listen(fd, SOMAXCONN) != 0) {
      last_error = std::strerror(errno);
      close(fd);
      fd = -1;
    }
  }
  freeaddrinfo(found);
  if (fd < 0) return absl::UnavailableError(absl::StrCat(where, ": cannot listen: ", last_error));
  return fd;
}

}  // namespace

int BoundPort(int fd) {
  sockaddr_storage addr{};
  socklen_t len = sizeof(addr);
  if (getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len) != 0) return -1;
  if (addr.ss_family == AF_INET) return ntohs(reinterpret_cast<sockaddr_in*>(&addr)->sin_port);
  if (addr.ss_family == AF_INET6) return ntohs(reinterpret_cast<sockaddr_in6*>(&addr)->sin6_port);
  return -1;
}

}  // namespace equidiff::server
