// The one way the client connects: every subcommand (predict, stream, load, health) builds its
// channel here, so an address list means the same thing everywhere. "host:port" connects to
// one server; "a:p,b:q,..." balances calls round robin over all of them.
#pragma once

#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "grpcpp/grpcpp.h"

namespace equidiff::client {

// The gRPC target for a comma-separated address list: the address itself when there is one,
// "ipv4:a,b" (or "ipv6:...") when there are several. Refuses empty entries.
absl::StatusOr<std::string> TargetForAddresses(const std::string& addresses);

// A channel to `addresses` with the round_robin policy (for one address it changes nothing).
// `credentials` defaults to plaintext.
absl::StatusOr<std::shared_ptr<grpc::Channel>> MakeChannel(
    const std::string& addresses, std::shared_ptr<grpc::ChannelCredentials> credentials = nullptr);

}  // namespace equidiff::client
