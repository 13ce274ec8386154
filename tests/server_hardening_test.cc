// The real server on loopback, for what a public endpoint needs beyond correct answers:
// start-up refuses bad or taken addresses, health answers for the service name, a body that
// does not decode gets INVALID_ARGUMENT with a message, impossible histories are refused or
// left out (and the reply says so), nothing non-finite is returned with OK, and slow HTTP
// connections cannot starve /metrics.
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <future>
#include <sstream>
#include <string>
#include <thread>

#include "support/test_scenes.h"  // Eigen first: httplib.h defines macros that clash with its BLAS path
#include "equidiff/v1/equidiff.grpc.pb.h"
#include "gmock/gmock.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "grpcpp/generic/generic_stub.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "httplib.h"
#include "ops/inference_server.h"
#include "api/response_builder.h"
#include "support/loopback_server_options.h"

namespace equidiff::server {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

std::string FixtureWeights() { return testing::FixtureDir() + "/parity_weights.safetensors"; }

std::unique_ptr<InferenceServer> StartOnLoopback(const std::string& weights = FixtureWeights()) {
  ServerOptions o = equidiff::testing::LoopbackServerOptions();
  o.address = "127.0.0.1:0";
  o.metrics_address = "127.0.0.1:0";
  auto s = InferenceServer::Start(weights, o);
  EXPECT_TRUE(s.ok()) << s.status();
  return s.ok() ? std::move(*s) : nullptr;
}

std::shared_ptr<grpc::Channel> Channel(int port) {
  return grpc::CreateChannel("127.0.0.1:" + std::to_string(port), grpc::InsecureChannelCredentials());
}

// A plain loopback listener without SO_REUSEPORT, as another program would hold a port.
struct ForeignListener {
  ForeignListener() {
    fd = socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    EXPECT_EQ(bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof(a)), 0);
    EXPECT_EQ(listen(fd, 4), 0);
    socklen_t len = sizeof(a);
    getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
    port = ntohs(a.sin_port);
  }
  ~ForeignListener() { close(fd); }
  int fd, port;
};

TEST(ServerStartupTest, MetricsAddressThatIsNotHostPortIsAClearError) {
  for (const char* bad : {"127.0.0.1:abc", "127.0.0.1", "127.0.0.1:70000", ":9090", "127.0.0.1:-1"}) {
    ServerOptions o = equidiff::testing::LoopbackServerOptions();
    o.address = "127.0.0.1:0";
    o.metrics_address = bad;
    auto s = InferenceServer::Start(FixtureWeights(), o);
    ASSERT_FALSE(s.ok()) << bad;
    EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument) << bad;
    EXPECT_THAT(std::string(s.status().message()), HasSubstr("--metrics_address '" + std::string(bad) + "'"));
  }
}

TEST(ServerStartupTest, PortsHeldByAnotherProgramAreAClearError) {
  ForeignListener other;
  const std::string taken = "127.0.0.1:" + std::to_string(other.port);
  ServerOptions o = equidiff::testing::LoopbackServerOptions();
  o.address = "127.0.0.1:0";
  o.metrics_address = taken;
  auto s = InferenceServer::Start(FixtureWeights(), o);
  ASSERT_FALSE(s.ok());
  EXPECT_THAT(std::string(s.status().message()), HasSubstr("--metrics_address " + taken + ": cannot listen"));
  o.address = taken;
  o.metrics_address = "127.0.0.1:0";
  s = InferenceServer::Start(FixtureWeights(), o);
  ASSERT_FALSE(s.ok());
  EXPECT_THAT(std::string(s.status().message()), HasSubstr("--address " + taken + ": cannot listen"));
}

// SO_REUSEPORT (httplib's and gRPC's default) would let a second server bind the same ports
// silently and take half the traffic.
TEST(ServerStartupTest, ASecondServerOnTheSamePortsIsRefused) {
  auto first = StartOnLoopback();
  ASSERT_NE(first, nullptr);
  ServerOptions o = equidiff::testing::LoopbackServerOptions();
  o.address = "127.0.0.1:0";
  o.metrics_address = "127.0.0.1:" + std::to_string(first->metrics_port());
  auto second = InferenceServer::Start(FixtureWeights(), o);
  ASSERT_FALSE(second.ok());
  EXPECT_THAT(std::string(second.status().message()), HasSubstr("Address already in use"));
  o.address = "127.0.0.1:" + std::to_string(first->port());
  o.metrics_address = "127.0.0.1:0";
  second = InferenceServer::Start(FixtureWeights(), o);
  ASSERT_FALSE(second.ok());
  EXPECT_THAT(std::string(second.status().message()), HasSubstr("Address already in use"));
}

TEST(ServerHealthTest, HealthAnswersForTheServiceNameAndOverHttp) {
  auto server = StartOnLoopback();
  ASSERT_NE(server, nullptr);
  auto health = grpc::health::v1::Health::NewStub(Channel(server->port()));
  for (const std::string name : {"", "equidiff.v1.EquiDiff"}) {
    grpc::ClientContext ctx;
    grpc::health::v1::HealthCheckRequest req;
    req.set_service(name);
    grpc::health::v1::HealthCheckResponse h;
    auto st = health->Check(&ctx, req, &h);
    ASSERT_TRUE(st.ok()) << "'" << name << "': " << st.error_message();
    EXPECT_EQ(h.status(), grpc::health::v1::HealthCheckResponse::SERVING) << name;
  }
  httplib::Client http("127.0.0.1", server->metrics_port());
  auto res = http.Get("/healthz");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200);
  EXPECT_EQ(res->body, "SERVING\n");
  server->Shutdown(std::chrono::milliseconds(0));
  grpc::ClientContext ctx;
  grpc::health::v1::HealthCheckRequest req;
  req.set_service("equidiff.v1.EquiDiff");
  grpc::health::v1::HealthCheckResponse h;
  EXPECT_FALSE(health->Check(&ctx, req, &h).ok() && h.status() == grpc::health::v1::HealthCheckResponse::SERVING);
}

grpc::Status RawCall(int port, const std::string& method, const std::string& body) {
  grpc::GenericStub stub(Channel(port));
  grpc::Slice slice(body);
  grpc::ByteBuffer request(&slice, 1), response;
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  std::promise<grpc::Status> done;
  stub.UnaryCall(&ctx, method, grpc::StubOptions(), &request, &response, [&](grpc::Status s) { done.set_value(s); });
  return done.get_future().get();
}

TEST(ServerDecodeTest, ABodyThatDoesNotDecodeIsInvalidArgumentWithAMessage) {
  auto server = StartOnLoopback();
  ASSERT_NE(server, nullptr);
  const std::string garbage("\xff\xff\xff\xff\xff\x0f\x07", 7);  // an unterminated varint tag
  for (const std::string method : {"Predict", "GetModelInfo"}) {
    auto st = RawCall(server->port(), "/equidiff.v1.EquiDiff/" + method, garbage);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << method << ": " << st.error_message();
    EXPECT_THAT(st.error_message(), HasSubstr("is not a valid equidiff.v1.")) << method;
  }
  auto metrics = server->metrics().Render();
  EXPECT_THAT(metrics, HasSubstr("equidiff_requests_total{method=\"Predict\",code=\"INVALID_ARGUMENT\"} 1"));
  // A body that decodes but says nothing is refused by validation, as before.
  auto empty = RawCall(server->port(), "/equidiff.v1.EquiDiff/Predict", "");
  EXPECT_EQ(empty.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(empty.error_message(), HasSubstr("agents: the request has no agents"));
}

// The scene: v0, v1, v2 driving north at 20 m/s in three lanes, 5 Hz.
v1::PredictRequest ThreeLanes(double v1_last_y) {
  v1::PredictRequest r;
  auto add = [&](const std::string& id, double x, double y0, double last_y) {
    auto* a = r.add_agents();
    a->set_id(id);
    for (int k = 0; k < 15; ++k) {
      auto* p = a->add_history();
      p->set_x(x);
      p->set_y(k < 14 ? y0 + 4 * k : last_y);
    }
  };
  add("v0", 0, 0, 56);
  add("v2", 7.2, 20, 76);
  if (!std::isnan(v1_last_y)) add("v1", 3.6, 6, v1_last_y);
  r.set_samples_per_target(8);
  r.set_seed(3);
  r.set_sampler(v1::SAMPLER_DDIM);
  r.set_ddim_steps(10);
  return r;
}

const v1::TargetPrediction* Find(const v1::PredictResponse& r, const std::string& id) {
  for (const auto& t : r.targets())
    if (t.id() == id) return &t;
  return nullptr;
}

TEST(ServerPlausibilityTest, AGlitchingNeighbourIsLeftOutAndTheReplySaysSo) {
  auto server = StartOnLoopback(EQUIDIFF_SHIPPED_WEIGHTS);
  ASSERT_NE(server, nullptr);
  auto stub = v1::EquiDiff::NewStub(Channel(server->port()));
  auto predict = [&](const v1::PredictRequest& r, v1::PredictResponse* resp) {
    grpc::ClientContext ctx;
    return stub->Predict(&ctx, r, resp);
  };
  // As the issue wrote it (v1's last step 8 m: 40 m/s, possible): every target predicted,
  // v0 about 100 m ahead of where it is now (y = 56).
  v1::PredictResponse literal;
  ASSERT_TRUE(predict(ThreeLanes(66), &literal).ok());
  ASSERT_EQ(literal.targets_size(), 3);
  EXPECT_EQ(literal.ignored_agents_size(), 0);
  EXPECT_GT(Find(literal, "v0")->steps(24).mean().y(), 120);
  EXPECT_LT(Find(literal, "v0")->steps(24).mean().y(), 200);
  // v1 jumps 60 m in 0.2 s (300 m/s): a tracker glitch. It is nobody's neighbour and not
  // predicted; v0 and v2 get exactly the answer they get without v1 in the request.
  v1::PredictResponse glitch, without;
  ASSERT_TRUE(predict(ThreeLanes(118), &glitch).ok());
  ASSERT_TRUE(predict(ThreeLanes(NAN), &without).ok());
  ASSERT_EQ(glitch.ignored_agents_size(), 1);
  EXPECT_EQ(glitch.ignored_agents(0).id(), "v1");
  EXPECT_THAT(glitch.ignored_agents(0).reason(), HasSubstr("history moves 60 m between points 13 and 14 (300 m/s"));
  ASSERT_EQ(glitch.targets_size(), 2);
  for (const std::string id : {"v0", "v2"}) {
    ASSERT_NE(Find(glitch, id), nullptr);
    EXPECT_EQ(Find(glitch, id)->num_neighbours(), 1) << id;
    EXPECT_EQ(Find(glitch, id)->steps(24).mean().y(), Find(without, id)->steps(24).mean().y()) << id;
    EXPECT_EQ(Find(glitch, id)->steps(24).mean().x(), Find(without, id)->steps(24).mean().x()) << id;
  }
  // Asked for by name, the glitching agent is refused, naming it.
  v1::PredictRequest named = ThreeLanes(118);
  named.add_target_ids("v1");
  v1::PredictResponse resp;
  auto st = predict(named, &resp);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(st.error_message(), HasSubstr("agents[2]: target 'v1' history moves 60 m"));
}

TEST(ServerPlausibilityTest, ImpossibleDisplacementsAndCoordinatesAreRefused) {
  auto server = StartOnLoopback();
  ASSERT_NE(server, nullptr);
  auto stub = v1::EquiDiff::NewStub(Channel(server->port()));
  v1::PredictRequest r = ThreeLanes(NAN);
  r.add_target_ids("v0");
  r.mutable_agents(0)->mutable_history(14)->set_y(1e20);  // 1e20 m in one step
  v1::PredictResponse resp;
  grpc::ClientContext ctx;
  auto st = stub->Predict(&ctx, r, &resp);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(st.error_message(), HasSubstr("agents[0].history[14] is more than 1e+08 m from the origin"));
  r.mutable_agents(0)->mutable_history(14)->set_y(56 + 1e6);  // far, but inside the world
  grpc::ClientContext ctx2;
  st = stub->Predict(&ctx2, r, &resp);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(st.error_message(), HasSubstr("target 'v0' history moves"));
  EXPECT_THAT(st.error_message(), HasSubstr("no vehicle exceeds 90 m/s"));
}

// The last guard: whatever the engine produced, a non-finite number never leaves with OK.
TEST(ResponseBuilderTest, NonFiniteResultsAreInternalNotOk) {
  Work w;
  PreparedTarget t;
  t.id = "t";
  t.heading = {1, 0};
  w.request.targets.push_back(t);
  w.request.samples = 2;
  std::vector<Point> fine(25, Point{1, 2});
  w.samples = {{fine, fine}};
  v1::PredictResponse ok;
  EXPECT_TRUE(BuildResponse(w, 0.2, "m", &ok).ok());
  w.samples[0][1][7].y = NAN;
  v1::PredictResponse bad;
  auto s = BuildResponse(w, 0.2, "m", &bad);
  EXPECT_EQ(s.code(), absl::StatusCode::kInternal);
  EXPECT_THAT(std::string(s.message()), HasSubstr("prediction for target 't' is not finite (a sample at step 8)"));
  w.samples[0][1][7].y = 1e200;  // finite samples whose squares overflow: the covariance is Inf
  w.samples[0][0][7].y = -1e200;
  s = BuildResponse(w, 0.2, "m", &bad);
  EXPECT_EQ(s.code(), absl::StatusCode::kInternal);
  EXPECT_THAT(std::string(s.message()), HasSubstr("a statistic at step 8"));
}

// Connections waiting in the accept queue of the socket listening on 127.0.0.1:`port` (for a
// listening socket the kernel reports that queue as rx_queue in /proc/net/tcp); -1 if not found.
int PendingAccepts(int port) {
  std::ifstream tcp("/proc/net/tcp");
  std::string line;
  char want[32];
  std::snprintf(want, sizeof(want), "0100007F:%04X", port);
  while (std::getline(tcp, line)) {
    std::istringstream fields(line);
    std::string slot, local, remote, state, queues;
    fields >> slot >> local >> remote >> state >> queues;
    if (local == want && state == "0A" && queues.size() == 17) return std::stoi(queues.substr(9), nullptr, 16);
  }
  return -1;
}

// Connections that open and then trickle (or send nothing) must not take every /metrics
// worker: httplib's default of 8 workers and a 5 s read timeout, kept alive for 5 requests,
// let 8 such connections block scrapes.
TEST(MetricsEndpointTest, SlowConnectionsDoNotBlockAScrape) {
  auto server = StartOnLoopback();
  ASSERT_NE(server, nullptr);
  std::vector<int> slow;
  for (int i = 0; i < 16; ++i) {
    int fd = socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_port = htons(server->metrics_port());
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    ASSERT_EQ(connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof(a)), 0);
    const std::string partial = "GET /metrics HTTP/1.1\r\nHost: x\r\n";  // never finished
    ASSERT_EQ(write(fd, partial.data(), partial.size()), static_cast<ssize_t>(partial.size()));
    slow.push_back(fd);
  }
  // Once the endpoint has accepted all 16 they are in its workers' FIFO task queue, ahead of any
  // connection made later, so the scrape below comes after them; a server whose workers they
  // could all hold would make it wait for the read timeout.
  int pending = -1;
  for (int i = 0; i < 1000 && (pending = PendingAccepts(server->metrics_port())) != 0; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  ASSERT_EQ(pending, 0) << "the metrics endpoint did not accept the slow connections within 5 s"
                        << " (-1: its listening socket is not in /proc/net/tcp)";
  httplib::Client http("127.0.0.1", server->metrics_port());
  http.set_connection_timeout(2, 0);
  http.set_read_timeout(2, 0);
  const auto t0 = std::chrono::steady_clock::now();
  auto res = http.Get("/metrics");
  ASSERT_TRUE(res) << "the scrape got no answer";
  EXPECT_EQ(res->status, 200);
  // Sooner than the 1 s read timeout: the scrape did not wait for a slow connection to give up.
  EXPECT_LT(std::chrono::steady_clock::now() - t0, std::chrono::milliseconds(900));
  for (int fd : slow) close(fd);
}

}  // namespace
}  // namespace equidiff::server
