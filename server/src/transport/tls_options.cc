#include "transport/tls_options.h"

#include <openssl/err.h>
#include <openssl/pem.h>
#include <openssl/x509.h>

#include <fstream>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "grpcpp/security/server_credentials.h"

namespace equidiff::server {
namespace {

// gRPC takes any key and certificate and fails only at each handshake, with the server
// already reporting SERVING; a key that does not belong to the certificate is caught here.
absl::Status CheckKeyMatchesCertificate(const std::string& cert_pem, const std::string& key_pem,
                                        const TlsOptions& tls) {
  BIO* cert_bio = BIO_new_mem_buf(cert_pem.data(), static_cast<int>(cert_pem.size()));
  BIO* key_bio = BIO_new_mem_buf(key_pem.data(), static_cast<int>(key_pem.size()));
  X509* cert = PEM_read_bio_X509(cert_bio, nullptr, nullptr, nullptr);
  EVP_PKEY* key = PEM_read_bio_PrivateKey(key_bio, nullptr, nullptr, nullptr);
  absl::Status status;
  if (cert == nullptr)
    status = absl::InvalidArgumentError(absl::StrCat("--ssl_cert ", tls.cert_file, ": no readable PEM certificate"));
  else if (key == nullptr)
    status = absl::InvalidArgumentError(absl::StrCat("--ssl_key ", tls.key_file, ": no readable PEM private key"));
  else if (X509_check_private_key(cert, key) != 1)
    status = absl::InvalidArgumentError(
        absl::StrCat("--ssl_key ", tls.key_file, " is not the private key of --ssl_cert ", tls.cert_file));
  ERR_clear_error();
  EVP_PKEY_free(key);
  X509_free(cert);
  BIO_free(key_bio);
  BIO_free(cert_bio);
  return status;
}

}  // namespace

absl::StatusOr<std::string> ReadPemFile(const std::string& path, const std::string& flag) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat(flag, " ", path, ": cannot open"));
  std::ostringstream buf;
  buf << in.rdbuf();
  std::string text = buf.str();
  if (text.find("-----BEGIN ") == std::string::npos)
    return absl::InvalidArgumentError(absl::StrCat(flag, " ", path, ": not a PEM file (no -----BEGIN line)"));
  return text;
}

absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> MakeServerCredentials(const TlsOptions& tls) {
  if (tls.cert_file.empty() && tls.key_file.empty()) {
    if (!tls.client_ca_file.empty())
      return absl::InvalidArgumentError("--ssl_client_ca needs --ssl_cert and --ssl_key (mutual TLS is TLS first)");
    return grpc::InsecureServerCredentials();
  }
  if (tls.cert_file.empty() || tls.key_file.empty())
    return absl::InvalidArgumentError("--ssl_cert and --ssl_key go together: give both or neither");
  auto cert = ReadPemFile(tls.cert_file, "--ssl_cert");
  if (!cert.ok()) return cert.status();
  auto key = ReadPemFile(tls.key_file, "--ssl_key");
  if (!key.ok()) return key.status();
  if (auto s = CheckKeyMatchesCertificate(*cert, *key, tls); !s.ok()) return s;
  grpc::SslServerCredentialsOptions o(GRPC_SSL_DONT_REQUEST_CLIENT_CERTIFICATE);
  o.pem_key_cert_pairs.push_back({*key, *cert});
  if (!tls.client_ca_file.empty()) {
    auto ca = ReadPemFile(tls.client_ca_file, "--ssl_client_ca");
    if (!ca.ok()) return ca.status();
    o.pem_root_certs = *ca;
    o.client_certificate_request = GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY;
  }
  auto creds = grpc::SslServerCredentials(o);
  if (!creds) return absl::InvalidArgumentError("--ssl_cert/--ssl_key: gRPC refused the certificate or key");
  return creds;
}

std::string DescribeTransport(const TlsOptions& tls) {
  if (tls.cert_file.empty()) return "plaintext";
  return tls.client_ca_file.empty() ? "TLS" : "mutual TLS";
}

}  // namespace equidiff::server
