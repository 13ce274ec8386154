#include "channel.h"

#include <arpa/inet.h>

#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"

namespace equidiff::client {
namespace {

// "1.2.3.4:port" (or "[::1]:port" when `v6`).
bool IsLiteralIpAndPort(const std::string& entry, bool v6) {
  const size_t colon = entry.rfind(':');
  if (colon == std::string::npos || colon + 1 == entry.size()) return false;
  std::string host = entry.substr(0, colon);
  if (v6) {
    if (host.size() < 2 || host.front() != '[' || host.back() != ']') return false;
    host = host.substr(1, host.size() - 2);
  }
  unsigned char buf[16];
  return inet_pton(v6 ? AF_INET6 : AF_INET, host.c_str(), buf) == 1;
}

}  // namespace

absl::StatusOr<std::string> TargetForAddresses(const std::string& addresses) {
  std::vector<std::string> parts = absl::StrSplit(addresses, ',');
  for (const auto& p : parts)
    if (p.empty()) return absl::InvalidArgumentError(absl::StrFormat("--address '%s' has an empty entry", addresses));
  if (parts.size() == 1) return parts[0];
  // gRPC's ipv4:/ipv6: schemes take a comma-separated list; each entry must be a literal IP
  // address, and one list cannot mix the two families.
  const bool v6 = absl::StartsWith(parts[0], "[");
  for (const auto& p : parts)
    if (!IsLiteralIpAndPort(p, v6))
      return absl::InvalidArgumentError(absl::StrFormat(
          "--address entry '%s': a list of several addresses needs literal %s addresses with ports (%s), one family "
          "for all",
          p, v6 ? "IPv6" : "IPv4", v6 ? "[::1]:50051" : "127.0.0.1:50051"));
  return (v6 ? "ipv6:" : "ipv4:") + absl::StrJoin(parts, ",");
}

absl::StatusOr<std::shared_ptr<grpc::Channel>> MakeChannel(const std::string& addresses,
                                                           std::shared_ptr<grpc::ChannelCredentials> credentials) {
  auto target = TargetForAddresses(addresses);
  if (!target.ok()) return target.status();
  if (!credentials) credentials = grpc::InsecureChannelCredentials();
  grpc::ChannelArguments args;
  args.SetLoadBalancingPolicyName("round_robin");
  return grpc::CreateCustomChannel(*target, credentials, args);
}

}  // namespace equidiff::client
