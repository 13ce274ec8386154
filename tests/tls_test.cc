// TLS and mutual TLS on the real server (loopback), with a CA and certificates made by openssl
// for this run (tests/tls/make_certs.sh): a TLS client that trusts the CA is served, a
// plaintext client is refused; under mutual TLS a client without a certificate, or with one
// another CA signed, is refused; /metrics and /healthz stay plaintext HTTP for probes; the
// client binary's --ca/--cert/--key reach the server.
#include <unistd.h>

#include <cstdlib>
#include <fstream>
#include <sstream>

#include "support/test_scenes.h"  // Eigen first: httplib.h defines macros that clash with its BLAS path
#include "equidiff/v1/equidiff.grpc.pb.h"
#include "gmock/gmock.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "httplib.h"
#include "ops/inference_server.h"
#include "support/certificates_test.h"
#include "tls_credentials.h"
#include "support/loopback_server_options.h"

namespace equidiff::server {
namespace {

using ::testing::HasSubstr;

class TlsTest : public testing::CertificatesTest {
 protected:
  std::unique_ptr<InferenceServer> Start(bool mutual) {
    ServerOptions o = equidiff::testing::LoopbackServerOptions();
    o.address = "127.0.0.1:0";
    o.metrics_address = "127.0.0.1:0";
    o.tls = {File("server.pem"), File("server.key"), mutual ? File("ca.pem") : ""};
    auto s = InferenceServer::Start(testing::FixtureDir() + "/parity_weights.safetensors", o);
    EXPECT_TRUE(s.ok()) << s.status();
    return s.ok() ? std::move(*s) : nullptr;
  }

  // GetModelInfo through the client library's credentials; the status says whether it got in.
  static grpc::Status Call(int port, const client::ClientTls& tls) {
    auto creds = client::MakeChannelCredentials(tls);
    EXPECT_TRUE(creds.ok()) << creds.status();
    auto stub = v1::EquiDiff::NewStub(grpc::CreateChannel("127.0.0.1:" + std::to_string(port), *creds));
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
    v1::ModelInfo info;
    auto st = stub->GetModelInfo(&ctx, {}, &info);
    if (st.ok()) EXPECT_EQ(info.weights_sha256().size(), 64u);
    return st;
  }
};

TEST_F(TlsTest, TlsServesClientsThatTrustTheCaAndRefusesPlaintext) {
  auto server = Start(/*mutual=*/false);
  ASSERT_NE(server, nullptr);
  EXPECT_TRUE(Call(server->port(), {File("ca.pem"), "", ""}).ok());
  const auto plaintext = Call(server->port(), {});
  EXPECT_EQ(plaintext.error_code(), grpc::StatusCode::UNAVAILABLE) << plaintext.error_message();
  // A client that trusts another CA does not accept this server.
  EXPECT_FALSE(Call(server->port(), {File("other-ca.pem"), "", ""}).ok());
}

TEST_F(TlsTest, MutualTlsRefusesClientsWithoutTheRightCertificate) {
  auto server = Start(/*mutual=*/true);
  ASSERT_NE(server, nullptr);
  const int port = server->port();
  EXPECT_TRUE(Call(port, {File("ca.pem"), File("client.pem"), File("client.key")}).ok());
  const auto no_cert = Call(port, {File("ca.pem"), "", ""});
  EXPECT_EQ(no_cert.error_code(), grpc::StatusCode::UNAVAILABLE) << no_cert.error_message();
  const auto wrong_ca = Call(port, {File("ca.pem"), File("other-client.pem"), File("other-client.key")});
  EXPECT_EQ(wrong_ca.error_code(), grpc::StatusCode::UNAVAILABLE) << wrong_ca.error_message();
  EXPECT_EQ(Call(port, {}).error_code(), grpc::StatusCode::UNAVAILABLE);
  // Health over gRPC with the client certificate; over plain HTTP for probes; metrics too.
  auto creds = client::MakeChannelCredentials({File("ca.pem"), File("client.pem"), File("client.key")});
  ASSERT_TRUE(creds.ok());
  auto health = grpc::health::v1::Health::NewStub(grpc::CreateChannel("127.0.0.1:" + std::to_string(port), *creds));
  grpc::ClientContext hctx;
  grpc::health::v1::HealthCheckResponse h;
  ASSERT_TRUE(health->Check(&hctx, {}, &h).ok());
  EXPECT_EQ(h.status(), grpc::health::v1::HealthCheckResponse::SERVING);
  httplib::Client http("127.0.0.1", server->metrics_port());
  auto healthz = http.Get("/healthz");
  ASSERT_TRUE(healthz);
  EXPECT_EQ(healthz->status, 200);
  auto metrics = http.Get("/metrics");
  ASSERT_TRUE(metrics);
  EXPECT_THAT(metrics->body, HasSubstr("equidiff_requests_total{method=\"GetModelInfo\",code=\"OK\"} 1"));
}

TEST_F(TlsTest, TheClientBinaryConnectsWithItsTlsFlags) {
  auto server = Start(/*mutual=*/true);
  ASSERT_NE(server, nullptr);
  const std::string base = std::string(EQUIDIFF_CLIENT_BIN) + " health --address 127.0.0.1:" +
                           std::to_string(server->port()) + " --deadline 5 --ca " + File("ca.pem");
  EXPECT_EQ(std::system((base + " --cert " + File("client.pem") + " --key " + File("client.key") + " >/dev/null").c_str()), 0);
  EXPECT_NE(std::system((base + " >/dev/null 2>&1").c_str()), 0);
  EXPECT_NE(std::system((base + " --cert " + File("client.pem") + " >/dev/null 2>&1").c_str()), 0);  // no --key
}

TEST_F(TlsTest, BadTlsFilesStopStartUpNamingTheFlag) {
  ServerOptions o = equidiff::testing::LoopbackServerOptions();
  o.address = "127.0.0.1:0";
  const std::string weights = testing::FixtureDir() + "/parity_weights.safetensors";
  o.tls = {File("missing.pem"), File("server.key"), ""};
  auto s = InferenceServer::Start(weights, o);
  ASSERT_FALSE(s.ok());
  EXPECT_THAT(std::string(s.status().message()), HasSubstr("--ssl_cert " + File("missing.pem") + ": cannot open"));
  o.tls = {File("server.pem"), "", ""};
  s = InferenceServer::Start(weights, o);
  ASSERT_FALSE(s.ok());
  EXPECT_THAT(std::string(s.status().message()), HasSubstr("--ssl_cert and --ssl_key go together"));
  o.tls = {"", "", File("ca.pem")};
  s = InferenceServer::Start(weights, o);
  ASSERT_FALSE(s.ok());
  EXPECT_THAT(std::string(s.status().message()), HasSubstr("--ssl_client_ca needs --ssl_cert and --ssl_key"));
  o.tls = {File("server.pem"), File("client.key"), ""};  // a key, but another certificate's
  s = InferenceServer::Start(weights, o);
  ASSERT_FALSE(s.ok());
  EXPECT_THAT(std::string(s.status().message()),
              HasSubstr("--ssl_key " + File("client.key") + " is not the private key of --ssl_cert"));
  o.tls = {File("server.ext"), File("server.key"), ""};  // exists, is not PEM
  s = InferenceServer::Start(weights, o);
  ASSERT_FALSE(s.ok());
  EXPECT_THAT(std::string(s.status().message()), HasSubstr("not a PEM file"));
}

}  // namespace
}  // namespace equidiff::server
