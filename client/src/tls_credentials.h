// The client's side of the server's TLS: --ca (the CA that signed the server's certificate),
// and for mutual TLS --cert/--key (this client's certificate and key). None given: plaintext.
#pragma once

#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "grpcpp/security/credentials.h"

namespace equidiff::client {

struct ClientTls {
  std::string ca_file;    // PEM CA bundle; empty with cert/key set: the system's roots
  std::string cert_file;  // PEM client certificate (mutual TLS)
  std::string key_file;   // PEM key of cert_file
};

// Reads the files (errors name the flag and the file) and builds the channel credentials.
absl::StatusOr<std::shared_ptr<grpc::ChannelCredentials>> MakeChannelCredentials(const ClientTls& tls);

}  // namespace equidiff::client
