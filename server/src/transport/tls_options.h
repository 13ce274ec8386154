// Transport security of the gRPC port: plaintext (the default), TLS with a server certificate,
// or mutual TLS where every client must present a certificate signed by a given CA.
#pragma once

#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "grpcpp/security/server_credentials.h"

namespace equidiff::server {

struct TlsOptions {
  std::string cert_file;       // PEM server certificate chain; empty = plaintext
  std::string key_file;        // PEM private key of that certificate
  std::string client_ca_file;  // PEM CA bundle; set = mutual TLS (clients without a valid certificate are refused)
};

// Reads the files (errors name the flag and the file) and builds the credentials.
absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> MakeServerCredentials(const TlsOptions& tls);

// "plaintext", "TLS" or "mutual TLS", for the start-up log line.
std::string DescribeTransport(const TlsOptions& tls);

// The contents of a PEM file; `flag` names it in errors (missing, unreadable, not PEM).
absl::StatusOr<std::string> ReadPemFile(const std::string& path, const std::string& flag);

}  // namespace equidiff::server
