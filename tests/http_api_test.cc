// The HTTP/JSON API (docs/http-api.md) on the real server (loopback, the shipped weights):
// answers equal gRPC's bit for bit, streams are server-sent events, every bad request gets its
// HTTP status and gRPC's message, bodies are bounded, slow clients and departed ones do not hold
// the server, deadlines, TLS and mutual TLS, static files without path traversal; and the request
// log and the W3C traceparent echo on both transports.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <functional>
#include <regex>
#include <sstream>
#include <thread>

#include "support/test_scenes.h"  // Eigen first: httplib.h defines macros that clash with its BLAS path
#include "api/request_log.h"
#include "api/trace_context.h"
#include "equidiff/v1/equidiff.grpc.pb.h"
#include "gmock/gmock.h"
#include "google/protobuf/util/json_util.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "httplib.h"
#include "nlohmann/json.hpp"
#include "ops/inference_server.h"
#include "support/certificates_test.h"
#include "support/loopback_server_options.h"

namespace equidiff::server {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

void WaitFor(const std::function<bool()>& done, int tries, std::chrono::milliseconds every) {
  for (int i = 0; i < tries && !done(); ++i) std::this_thread::sleep_for(every);
}

std::unique_ptr<InferenceServer> StartServer(ServerOptions o = equidiff::testing::LoopbackServerOptions()) {
  o.http_address = "127.0.0.1:0";
  auto s = InferenceServer::Start(EQUIDIFF_SHIPPED_WEIGHTS, o);
  EXPECT_TRUE(s.ok()) << s.status();
  return s.ok() ? std::move(*s) : nullptr;
}

// `n` vehicles in neighbouring lanes, 15 points each at 0.2 s, driving along y.
v1::PredictRequest Request(int targets, int samples, v1::Sampler sampler, int ddim_steps = 10) {
  v1::PredictRequest r;
  for (int a = 0; a < std::max(targets, 3); ++a) {
    auto* agent = r.add_agents();
    agent->set_id("v" + std::to_string(a));
    for (int i = 0; i < 15; ++i) {
      auto* p = agent->add_history();
      p->set_x(3.7 * a + 0.01 * i);
      p->set_y(100.0 + (25.0 + a) * 0.2 * i);
    }
    if (a < targets) r.add_target_ids(agent->id());
  }
  r.set_samples_per_target(samples);
  r.set_seed(7);
  r.set_sampler(sampler);
  r.set_ddim_steps(ddim_steps);
  r.set_return_samples(true);
  return r;
}

std::string Json(const google::protobuf::Message& m) {
  std::string out;
  EXPECT_TRUE(google::protobuf::util::MessageToJsonString(m, &out).ok());
  return out;
}

std::unique_ptr<v1::EquiDiff::Stub> Stub(int port) {
  return v1::EquiDiff::NewStub(grpc::CreateChannel("127.0.0.1:" + std::to_string(port), grpc::InsecureChannelCredentials()));
}

httplib::Result Post(int port, const std::string& path, const std::string& body, httplib::Headers headers = {}) {
  httplib::Client c("127.0.0.1", port);
  c.set_read_timeout(60, 0);
  return c.Post(path.c_str(), headers, body, "application/json");
}

// The server-sent events of a stream body: each "data: " line's JSON.
std::vector<std::string> Events(const std::string& body) {
  std::vector<std::string> out;
  std::istringstream in(body);
  for (std::string line; std::getline(in, line);)
    if (line.rfind("data: ", 0) == 0) out.push_back(line.substr(6));
  return out;
}

std::string MetricsText(int port) {
  httplib::Client c("127.0.0.1", port);
  auto r = c.Get("/metrics");
  return r ? r->body : "";
}

// A raw loopback connection, for what an HTTP client library would not send.
int Connect(int port) {
  int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(port);
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  EXPECT_EQ(connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof(a)), 0);
  return fd;
}

void Send(int fd, const std::string& s) { ASSERT_EQ(send(fd, s.data(), s.size(), MSG_NOSIGNAL), static_cast<ssize_t>(s.size())); }

std::string ReadAll(int fd, int timeout_s) {
  timeval tv{timeout_s, 0};
  setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
  std::string out;
  char buf[4096];
  for (ssize_t n; (n = recv(fd, buf, sizeof(buf), 0)) > 0;) out.append(buf, n);
  return out;
}

class HttpApiTest : public ::testing::Test {
 protected:
  void SetUp() override {
    server_ = StartServer();
    ASSERT_NE(server_, nullptr);
    ASSERT_GT(server_->http_port(), 0);
  }
  std::unique_ptr<InferenceServer> server_;
};

TEST_F(HttpApiTest, PredictEqualsGrpcBitForBit) {
  for (v1::Sampler sampler : {v1::SAMPLER_DDIM, v1::SAMPLER_DDPM}) {
    const v1::PredictRequest req = Request(2, 8, sampler);
    v1::PredictResponse grpc_reply;
    grpc::ClientContext ctx;
    ASSERT_TRUE(Stub(server_->port())->Predict(&ctx, req, &grpc_reply).ok());
    auto res = Post(server_->http_port(), "/v1/predict", Json(req));
    ASSERT_TRUE(res);
    ASSERT_EQ(res->status, 200) << res->body;
    EXPECT_THAT(res->get_header_value("Content-Type"), HasSubstr("application/json"));
    v1::PredictResponse http_reply;
    ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(res->body, &http_reply).ok());
    ASSERT_EQ(http_reply.targets_size(), 2);
    ASSERT_EQ(http_reply.targets(0).samples_size(), 8);
    grpc_reply.clear_timings();
    http_reply.clear_timings();
    EXPECT_EQ(http_reply.SerializeAsString(), grpc_reply.SerializeAsString()) << "sampler " << sampler;
    // The streamed result too.
    auto stream = Post(server_->http_port(), "/v1/predict:stream", Json(req));
    ASSERT_TRUE(stream);
    ASSERT_EQ(stream->status, 200);
    const auto events = Events(stream->body);
    ASSERT_FALSE(events.empty());
    v1::PredictStreamResponse last;
    ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(events.back(), &last).ok());
    ASSERT_TRUE(last.has_result());
    last.mutable_result()->clear_timings();
    EXPECT_EQ(last.result().SerializeAsString(), grpc_reply.SerializeAsString());
  }
}

TEST_F(HttpApiTest, StreamSendsSnapshotsThenTheResult) {
  v1::PredictRequest req = Request(1, 4, v1::SAMPLER_DDIM, 20);
  req.set_snapshot_every(5);
  auto res = Post(server_->http_port(), "/v1/predict:stream", Json(req));
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200);
  EXPECT_THAT(res->get_header_value("Content-Type"), HasSubstr("text/event-stream"));
  const auto events = Events(res->body);
  ASSERT_GT(events.size(), 1u);
  for (size_t i = 0; i < events.size(); ++i) {
    v1::PredictStreamResponse msg;
    ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(events[i], &msg).ok()) << events[i];
    EXPECT_EQ(msg.has_result(), i + 1 == events.size()) << i;
    if (i + 1 < events.size()) EXPECT_TRUE(msg.has_snapshot());
  }
}

nlohmann::json ErrorBody(const httplib::Result& r) {
  auto j = nlohmann::json::parse(r->body, nullptr, false);
  EXPECT_FALSE(j.is_discarded()) << r->body;
  return j;
}

TEST_F(HttpApiTest, MalformedJsonAndUnknownFieldsAre400NamingTheProblem) {
  auto res = Post(server_->http_port(), "/v1/predict", "{\"agents\": [");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 400);
  auto j = ErrorBody(res);
  EXPECT_EQ(j["code"], "INVALID_ARGUMENT");
  EXPECT_THAT(j["message"].get<std::string>(), HasSubstr("is not a valid equidiff.v1.PredictRequest in JSON"));

  res = Post(server_->http_port(), "/v1/predict", "{\"agents\": [], \"bogusField\": 1}");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 400);
  EXPECT_THAT(ErrorBody(res)["message"].get<std::string>(), HasSubstr("bogusField"));

  res = Post(server_->http_port(), "/v1/predict:stream", "[1, 2]");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 400);
  EXPECT_EQ(ErrorBody(res)["code"], "INVALID_ARGUMENT");
}

TEST_F(HttpApiTest, BadFieldValueHasGrpcsMessage) {
  v1::PredictRequest req = Request(1, 4, v1::SAMPLER_DDIM);
  req.mutable_agents(0)->mutable_history(3)->set_x(std::nan(""));
  grpc::ClientContext ctx;
  v1::PredictResponse reply;
  const grpc::Status g = Stub(server_->port())->Predict(&ctx, req, &reply);
  ASSERT_EQ(g.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(g.error_message(), HasSubstr("agents[0].history[3] is not finite"));
  for (const char* path : {"/v1/predict", "/v1/predict:stream"}) {
    auto res = Post(server_->http_port(), path, Json(req));  // NaN is "NaN" in proto3 JSON
    ASSERT_TRUE(res);
    EXPECT_EQ(res->status, 400);
    auto j = ErrorBody(res);
    EXPECT_EQ(j["code"], "INVALID_ARGUMENT");
    EXPECT_EQ(j["message"], g.error_message());
  }
}

TEST_F(HttpApiTest, DeadlineHeader) {
  auto res = Post(server_->http_port(), "/v1/predict", Json(Request(1, 20, v1::SAMPLER_DDPM)),
                  {{"X-Request-Timeout-Ms", "1"}});
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 504) << res->body;
  EXPECT_EQ(ErrorBody(res)["code"], "DEADLINE_EXCEEDED");
  res = Post(server_->http_port(), "/v1/predict", Json(Request(1, 4, v1::SAMPLER_DDIM)), {{"X-Request-Timeout-Ms", "soon"}});
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 400);
  EXPECT_THAT(ErrorBody(res)["message"].get<std::string>(), HasSubstr("X-Request-Timeout-Ms"));
  res = Post(server_->http_port(), "/v1/predict", Json(Request(1, 4, v1::SAMPLER_DDIM)), {{"X-Request-Timeout-Ms", "60000"}});
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200);
}

TEST_F(HttpApiTest, ModelInfoAndHealth) {
  httplib::Client c("127.0.0.1", server_->http_port());
  auto res = c.Get("/v1/model");
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200);
  v1::ModelInfo info;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(res->body, &info).ok());
  grpc::ClientContext ctx;
  v1::ModelInfo grpc_info;
  ASSERT_TRUE(Stub(server_->port())->GetModelInfo(&ctx, {}, &grpc_info).ok());
  EXPECT_EQ(info.SerializeAsString(), grpc_info.SerializeAsString());
  res = c.Get("/healthz");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200);
  EXPECT_EQ(res->body, "SERVING\n");
  // The metrics on the page's own origin, for its charts.
  res = c.Get("/metrics");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200);
  EXPECT_NE(res->body.find("equidiff_queue_depth"), std::string::npos);
  EXPECT_EQ(info.max_stream_rows(), 320);  // the limits a client can check before sending
  EXPECT_GT(info.max_request_rows(), 0);
  EXPECT_GT(info.max_message_bytes(), 0);
  res = c.Get("/v1/nothing");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 404);
}

TEST(HttpApiLimits, BodyOverTheLimitIs413) {
  ServerOptions o = equidiff::testing::LoopbackServerOptions();
  o.max_message_bytes = 64 << 10;
  auto server = StartServer(o);
  ASSERT_NE(server, nullptr);
  auto res = Post(server->http_port(), "/v1/predict", std::string(100 << 10, ' '));
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 413);
  auto j = ErrorBody(res);
  EXPECT_EQ(j["code"], "RESOURCE_EXHAUSTED");
  EXPECT_THAT(j["message"].get<std::string>(), HasSubstr("65536 bytes"));
}

TEST(HttpApiLimits, SlowClientDoesNotHoldTheServer) {
  ServerOptions o = equidiff::testing::LoopbackServerOptions();
  o.http_threads = 2;
  o.http_timeout_seconds = 2;
  auto server = StartServer(o);
  ASSERT_NE(server, nullptr);
  // Headers, then nothing of the promised body.
  const int slow = Connect(server->http_port());
  Send(slow, "POST /v1/predict HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: 1000\r\n\r\n{");
  const auto t0 = std::chrono::steady_clock::now();
  for (int i = 0; i < 3; ++i) {
    auto res = Post(server->http_port(), "/v1/predict", Json(Request(1, 4, v1::SAMPLER_DDIM)));
    ASSERT_TRUE(res);
    EXPECT_EQ(res->status, 200);
  }
  // The stalled connection is closed once the read timeout passes (not held for ever).
  ReadAll(slow, 30);
  const double waited = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  close(slow);
  EXPECT_LT(waited, 15.0);
}

TEST_F(HttpApiTest, ClientDisconnectMidStreamCancels) {
  v1::PredictRequest req = Request(3, 100, v1::SAMPLER_DDPM);  // 300 rows x 200 steps: long enough to leave
  req.set_snapshot_every(1);
  const std::string body = Json(req);
  const int fd = Connect(server_->http_port());
  Send(fd, "POST /v1/predict:stream HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: " +
               std::to_string(body.size()) + "\r\n\r\n" + body);
  std::string got;
  char buf[4096];
  while (got.find("data: ") == std::string::npos) {
    const ssize_t n = recv(fd, buf, sizeof(buf), 0);
    ASSERT_GT(n, 0);
    got.append(buf, n);
  }
  ASSERT_THAT(got, HasSubstr("200 OK"));
  close(fd);
  const int mp = server_->metrics_port();
  const std::string cancelled = "equidiff_requests_total{method=\"PredictStream\",code=\"CANCELLED\"} 1";
  WaitFor([&] { return MetricsText(mp).find(cancelled) != std::string::npos; }, 1000, std::chrono::milliseconds(10));
  const std::string m = MetricsText(mp);
  EXPECT_THAT(m, HasSubstr(cancelled));
  EXPECT_THAT(m, HasSubstr("equidiff_active_rows 0\n"));
  EXPECT_THAT(m, Not(HasSubstr("method=\"PredictStream\",code=\"OK\"")));
}

TEST(HttpApiStatic, ServesFilesWithTypesAndRefusesTraversal) {
  std::string dir = ::testing::TempDir() + "equidiff-web-XXXXXX";
  ASSERT_NE(mkdtemp(dir.data()), nullptr);
  std::ofstream(dir + "/index.html") << "<!doctype html><title>t</title>";
  std::ofstream(dir + "/app.js") << "console.log(1);";
  ServerOptions o = equidiff::testing::LoopbackServerOptions();
  o.web_dir = dir;
  auto server = StartServer(o);
  ASSERT_NE(server, nullptr);
  httplib::Client c("127.0.0.1", server->http_port());
  auto res = c.Get("/");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200);
  EXPECT_THAT(res->get_header_value("Content-Type"), HasSubstr("text/html"));
  EXPECT_THAT(res->body, HasSubstr("<title>t</title>"));
  res = c.Get("/web/app.js");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200);
  EXPECT_THAT(res->get_header_value("Content-Type"), HasSubstr("text/javascript"));
  res = c.Get("/web/missing.css");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 404);
  for (const char* path : {"/web/../../etc/passwd", "/web/%2e%2e/%2e%2e/etc/passwd", "/web/..%2f..%2fetc%2fpasswd",
                           "/web//etc/passwd"}) {
    const int fd = Connect(server->http_port());
    Send(fd, std::string("GET ") + path + " HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n");
    const std::string reply = ReadAll(fd, 10);
    close(fd);
    EXPECT_THAT(reply, Not(HasSubstr("root:"))) << path;
    EXPECT_THAT(reply, Not(HasSubstr("200 OK"))) << path;
  }
  std::system(("rm -rf " + dir).c_str());
}

TEST(TraceContextTest, TakesUpValidOnesOnly) {
  const std::string good = "00-4bf92f3577b34da6a3ce929d0e0e4736-00f067aa0ba902b7-01";
  TraceContext t = TraceFromHeader(good);
  EXPECT_TRUE(t.from_caller);
  EXPECT_EQ(t.trace_id, "4bf92f3577b34da6a3ce929d0e0e4736");
  EXPECT_EQ(t.parent_id, "00f067aa0ba902b7");
  EXPECT_NE(t.span_id, t.parent_id);
  EXPECT_EQ(t.Header().substr(0, 36), good.substr(0, 36));
  for (const char* bad : {"", "00-4bf92f3577b34da6a3ce929d0e0e4736-00f067aa0ba902b7", "01-4bf92f3577b34da6a3ce929d0e0e4736-00f067aa0ba902b7-01",
                          "00-4BF92F3577B34DA6A3CE929D0E0E4736-00f067aa0ba902b7-01",
                          "00-00000000000000000000000000000000-00f067aa0ba902b7-01",
                          "00-4bf92f3577b34da6a3ce929d0e0e4736-0000000000000000-01",
                          "00-4bf92f3577b34da6a3ce929d0e0e473g-00f067aa0ba902b7-01"}) {
    TraceContext f = TraceFromHeader(bad);
    EXPECT_FALSE(f.from_caller) << bad;
    EXPECT_TRUE(std::regex_match(f.Header(), std::regex("00-[0-9a-f]{32}-[0-9a-f]{16}-01"))) << f.Header();
    EXPECT_NE(f.trace_id, "4bf92f3577b34da6a3ce929d0e0e4736");
  }
}

TEST(RequestLogTest, DropsAndCountsWhenTheSinkCannotKeepUp) {
  Metrics metrics;
  std::mutex mu;
  std::condition_variable cv;
  bool release = false;
  int written = 0, calls = 0;
  {
    RequestLog log(
        [&](const std::string& lines) {
          std::unique_lock<std::mutex> l(mu);
          ++calls;
          cv.notify_all();
          cv.wait(l, [&] { return release; });
          for (char c : lines) written += c == '\n';
        },
        &metrics, 4);
    RequestRecord r;
    r.method = "Predict";
    log.Add(r);  // taken by the log thread, which then blocks in the sink
    {
      std::unique_lock<std::mutex> l(mu);
      cv.wait(l, [&] { return calls == 1; });
    }
    const auto t0 = std::chrono::steady_clock::now();
    for (int i = 0; i < 10; ++i) log.Add(r);  // 4 fit, 6 are dropped, none waits for the sink
    EXPECT_LT(std::chrono::steady_clock::now() - t0, std::chrono::seconds(1));
    {
      std::lock_guard<std::mutex> l(mu);
      release = true;
    }
    cv.notify_all();
  }
  EXPECT_EQ(written, 5);
  EXPECT_THAT(metrics.Render(), HasSubstr("equidiff_request_log_dropped_total 6\n"));
}

// Reads the request log's lines once the server has stopped (its log thread has written them all).
std::vector<nlohmann::json> LogLines(const std::string& path) {
  std::vector<nlohmann::json> out;
  std::ifstream in(path);
  for (std::string line; std::getline(in, line);) {
    auto j = nlohmann::json::parse(line, nullptr, false);
    EXPECT_FALSE(j.is_discarded()) << line;
    out.push_back(j);
  }
  return out;
}

TEST(RequestLogServerTest, OneLinePerCallAndTraceparentEchoedOnBothTransports) {
  const std::string log = ::testing::TempDir() + "equidiff-request-log-" + std::to_string(getpid()) + ".jsonl";
  std::remove(log.c_str());
  const std::string trace = "4bf92f3577b34da6a3ce929d0e0e4736", parent = "00f067aa0ba902b7";
  const std::string incoming = "00-" + trace + "-" + parent + "-01";
  std::string grpc_echo, http_echo, fresh_echo;
  {
    ServerOptions o = equidiff::testing::LoopbackServerOptions();
    o.request_log = log;
    auto server = StartServer(o);
    ASSERT_NE(server, nullptr);
    const v1::PredictRequest req = Request(2, 5, v1::SAMPLER_DDIM, 10);
    grpc::ClientContext ctx;
    ctx.AddMetadata("traceparent", incoming);
    v1::PredictResponse reply;
    ASSERT_TRUE(Stub(server->port())->Predict(&ctx, req, &reply).ok());
    auto it = ctx.GetServerInitialMetadata().find("traceparent");
    ASSERT_NE(it, ctx.GetServerInitialMetadata().end());
    grpc_echo = std::string(it->second.data(), it->second.size());

    auto res = Post(server->http_port(), "/v1/predict", Json(req), {{"traceparent", incoming}});
    ASSERT_TRUE(res);
    ASSERT_EQ(res->status, 200);
    http_echo = res->get_header_value("traceparent");
    res = Post(server->http_port(), "/v1/predict", "{", {{"traceparent", "00-zz-yy-01"}});
    ASSERT_TRUE(res);
    EXPECT_EQ(res->status, 400);
    fresh_echo = res->get_header_value("traceparent");
  }
  const std::regex form("00-[0-9a-f]{32}-[0-9a-f]{16}-01");
  for (const std::string& echo : {grpc_echo, http_echo}) {
    ASSERT_TRUE(std::regex_match(echo, form)) << echo;
    EXPECT_EQ(echo.substr(3, 32), trace);
    EXPECT_NE(echo.substr(36, 16), parent);  // the server's own span
  }
  ASSERT_TRUE(std::regex_match(fresh_echo, form)) << fresh_echo;
  EXPECT_NE(fresh_echo.substr(3, 32), trace);

  const auto lines = LogLines(log);
  ASSERT_EQ(lines.size(), 3u);
  for (size_t i = 0; i < 2; ++i) {
    const auto& j = lines[i];
    EXPECT_EQ(j["transport"], i == 0 ? "grpc" : "http");
    EXPECT_EQ(j["method"], "Predict");
    EXPECT_EQ(j["code"], "OK");
    EXPECT_EQ(j["targets"], 2);
    EXPECT_EQ(j["samples"], 5);
    EXPECT_EQ(j["rows"], 10);
    EXPECT_EQ(j["sampler"], "ddim-10");
    EXPECT_EQ(j["trace_id"], trace);
    EXPECT_EQ(j["parent_span_id"], parent);
    EXPECT_EQ(j["span_id"], (i == 0 ? grpc_echo : http_echo).substr(36, 16));
    EXPECT_THAT(j["peer"].get<std::string>(), HasSubstr("127.0.0.1:"));
    EXPECT_THAT(j["model"].get<std::string>(), HasSubstr("equidiff"));
    EXPECT_GT(j["diffusion_ms"].get<double>(), 0);
    EXPECT_GE(j["queue_ms"].get<double>(), 0);
    EXPECT_GE(j["context_ms"].get<double>(), 0);
    EXPECT_TRUE(std::regex_match(j["time"].get<std::string>(),
                                 std::regex(R"(\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{3}Z)")));
  }
  EXPECT_EQ(lines[1]["http_status"], 200);
  EXPECT_EQ(lines[2]["code"], "INVALID_ARGUMENT");
  EXPECT_EQ(lines[2]["http_status"], 400);
  EXPECT_EQ(lines[2]["trace_id"], fresh_echo.substr(3, 32));
  std::remove(log.c_str());
}

class HttpTlsTest : public testing::CertificatesTest {
 protected:
  std::unique_ptr<InferenceServer> Start(bool mutual) {
    ServerOptions o = equidiff::testing::LoopbackServerOptions();
    o.tls = {File("server.pem"), File("server.key"), mutual ? File("ca.pem") : ""};
    return StartServer(o);
  }
  static httplib::Result Predict(httplib::SSLClient& c) {
    c.set_ca_cert_path(File("ca.pem").c_str());
    c.enable_server_certificate_verification(true);
    c.set_read_timeout(30, 0);
    return c.Post("/v1/predict", Json(Request(1, 4, v1::SAMPLER_DDIM)), "application/json");
  }
};

TEST_F(HttpTlsTest, TlsServesATrustingClientAndRefusesPlaintext) {
  auto server = Start(false);
  ASSERT_NE(server, nullptr);
  httplib::SSLClient c("127.0.0.1", server->http_port());
  auto res = Predict(c);
  ASSERT_TRUE(res) << httplib::to_string(res.error());
  EXPECT_EQ(res->status, 200);
  httplib::Client plain("127.0.0.1", server->http_port());
  plain.set_read_timeout(5, 0);
  auto p = plain.Get("/healthz");
  EXPECT_TRUE(!p || p->status != 200);
}

TEST_F(HttpTlsTest, MutualTlsNeedsACertificateOfTheCa) {
  auto server = Start(true);
  ASSERT_NE(server, nullptr);
  httplib::SSLClient with("127.0.0.1", server->http_port(), File("client.pem"), File("client.key"));
  auto res = Predict(with);
  ASSERT_TRUE(res) << httplib::to_string(res.error());
  EXPECT_EQ(res->status, 200);
  httplib::SSLClient without("127.0.0.1", server->http_port());
  EXPECT_FALSE(Predict(without));
  httplib::SSLClient other("127.0.0.1", server->http_port(), File("other-client.pem"), File("other-client.key"));
  EXPECT_FALSE(Predict(other));
}

}  // namespace
}  // namespace equidiff::server
