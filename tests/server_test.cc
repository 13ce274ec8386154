// The real gRPC server on a loopback port with real weights (the parity fixture's model:
// small, so the suite stays fast under ASan): results equal the offline engine, batching
// never changes them, every bad input gets its status and a message naming the field, and
// queue limits, deadlines, cancellation, shutdown, health and streaming behave.
#include <atomic>
#include <functional>
#include <future>
#include <thread>

#include "support/test_scenes.h"  // Eigen first: httplib.h defines macros that clash with its BLAS path
#include "equidiff/kernel_isa.h"
#include "equidiff/stats.h"
#include "equidiff/v1/equidiff.grpc.pb.h"
#include "gmock/gmock.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "httplib.h"
#include "ops/inference_server.h"
#include "absl/strings/str_cat.h"
#include "ops/cpu_budget.h"
#include "scheduling/step_times.h"
#include "support/scene_request.h"
#include "support/loopback_server_options.h"

namespace equidiff::server {
namespace {

using ::testing::HasSubstr;

std::string Weights() { return testing::FixtureDir() + "/parity_weights.safetensors"; }

std::unique_ptr<InferenceServer> StartServer(ServerOptions o = equidiff::testing::LoopbackServerOptions()) {
  auto s = InferenceServer::Start(Weights(), o);
  EXPECT_TRUE(s.ok()) << s.status();
  return s.ok() ? std::move(*s) : nullptr;
}

// Polls `done` every `every` until it holds or `tries` polls have passed: a slow machine is
// waited for, a broken server is not waited for forever. Returns whether it holds; the caller
// asserts on that (or on the state itself) afterwards.
bool WaitFor(const std::function<bool()>& done, int tries, std::chrono::milliseconds every) {
  for (int i = 0; i < tries && !done(); ++i) std::this_thread::sleep_for(every);
  return done();
}

// An unlabelled metric's value from the in-process server's Metrics; -1 if it is not there.
double MetricValue(InferenceServer& server, const std::string& name) {
  const std::string text = server.metrics().Render();
  const size_t at = text.find("\n" + name + " ");
  return at == std::string::npos ? -1 : std::stod(text.substr(at + name.size() + 2));
}

std::unique_ptr<v1::EquiDiff::Stub> Stub(int port) {
  return v1::EquiDiff::NewStub(grpc::CreateChannel("127.0.0.1:" + std::to_string(port), grpc::InsecureChannelCredentials()));
}

using testing::RequestFor;

// The offline engine's answer for the same request (neighbours chosen the same way).
JobResult Offline(const Engine& engine, const Scene& s, int samples, uint64_t seed, SamplerSpec sampler) {
  Scene scene = s;
  scene.neighbours = SelectNeighbours(s.target, s.neighbours, engine.config());
  auto r = engine.Run({{scene, samples, seed, sampler}});
  EXPECT_TRUE(r.ok());
  return (*r)[0];
}

void ExpectSame(const v1::TargetPrediction& got, const JobResult& want) {
  ASSERT_EQ(got.samples_size(), static_cast<int>(want.samples.size()));
  for (int i = 0; i < got.samples_size(); ++i)
    for (int t = 0; t < got.samples(i).points_size(); ++t) {
      ASSERT_EQ(got.samples(i).points(t).x(), want.samples[i][t].x) << "sample " << i << " step " << t;
      ASSERT_EQ(got.samples(i).points(t).y(), want.samples[i][t].y);
    }
}

class ServerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    server_ = StartServer();
    ASSERT_NE(server_, nullptr);
    stub_ = Stub(server_->port());
  }
  std::unique_ptr<InferenceServer> server_;
  std::unique_ptr<v1::EquiDiff::Stub> stub_;
};

TEST_F(ServerTest, PredictEqualsOfflineEngineAndStatsAreConsistent) {
  std::mt19937 gen(11);
  Scene s = testing::RandomScene(gen, 4, {1200, -300});
  for (SamplerSpec sampler : {SamplerSpec{SamplerKind::kDdim, 10}, SamplerSpec{}}) {
    v1::PredictResponse resp;
    grpc::ClientContext ctx;
    auto status = stub_->Predict(&ctx, RequestFor(s, 6, 9, sampler), &resp);
    ASSERT_TRUE(status.ok()) << status.error_message();
    ASSERT_EQ(resp.targets_size(), 1);
    const auto& t = resp.targets(0);
    EXPECT_EQ(t.id(), "t");
    EXPECT_EQ(t.num_neighbours(), 4);
    JobResult want = Offline(server_->engine(), s, 6, 9, sampler);
    ExpectSame(t, want);
    ASSERT_EQ(t.steps_size(), 25);
    auto stats = ComputeStepStats(want.samples, HeadingOf(s.target), 0.2);
    EXPECT_DOUBLE_EQ(t.steps(24).mean().x(), stats[24].mean.x);
    EXPECT_DOUBLE_EQ(t.steps(24).ellipse95().semi_major(), stats[24].semi_major);
    EXPECT_NEAR(t.steps(24).t(), 5.0, 1e-12);
    EXPECT_GE(t.steps(24).distance_p90(), t.steps(24).distance_p50());
    EXPECT_THAT(resp.model_version(), HasSubstr("equidiff-"));
    EXPECT_GT(resp.timings().diffusion_ms(), 0);
  }
}

TEST_F(ServerTest, SixtyFourConcurrentClientsEachGetTheirSoloResult) {
  std::mt19937 gen(5);
  struct Call {
    Scene scene;
    int samples;
    uint64_t seed;
    SamplerSpec sampler;
  };
  std::vector<Call> calls;
  for (int i = 0; i < 64; ++i)
    calls.push_back({testing::RandomScene(gen, i % 7, {50.0 * i, 0}), 1 + i % 12, 100u + i,
                     i % 3 == 0 ? SamplerSpec{} : SamplerSpec{SamplerKind::kDdim, 5 + i % 20}});
  std::vector<std::future<std::pair<grpc::Status, v1::PredictResponse>>> results;
  for (const Call& c : calls)
    results.push_back(std::async(std::launch::async, [&, c] {
      auto stub = Stub(server_->port());
      grpc::ClientContext ctx;
      v1::PredictResponse resp;
      auto st = stub->Predict(&ctx, RequestFor(c.scene, c.samples, c.seed, c.sampler), &resp);
      return std::make_pair(st, resp);
    }));
  for (size_t i = 0; i < calls.size(); ++i) {
    auto [st, resp] = results[i].get();
    ASSERT_TRUE(st.ok()) << "call " << i << ": " << st.error_message();
    ExpectSame(resp.targets(0), Offline(server_->engine(), calls[i].scene, calls[i].samples, calls[i].seed, calls[i].sampler));
  }
}

TEST_F(ServerTest, BadInputsGetInvalidArgumentNamingTheField) {
  std::mt19937 gen(2);
  const v1::PredictRequest good = RequestFor(testing::RandomScene(gen, 2), 3, 1, {SamplerKind::kDdim, 5});
  struct Case {
    std::string name, want;
    std::function<void(v1::PredictRequest&)> mutate;
  };
  std::vector<Case> cases = {
      {"no agents", "agents: the request has no agents", [](auto& r) { r.clear_agents(); }},
      {"short history", "target 't' has 14 points, a target needs 15",
       [](auto& r) { r.mutable_agents(0)->mutable_history()->RemoveLast(); }},
      {"NaN", "agents[1].history[3] is not finite", [](auto& r) { r.mutable_agents(1)->mutable_history(3)->set_x(NAN); }},
      {"Inf", "agents[0].history[0] is not finite", [](auto& r) { r.mutable_agents(0)->mutable_history(0)->set_y(INFINITY); }},
      {"duplicate id", "agents[2].id 'n0' duplicates agents[1].id", [](auto& r) { r.mutable_agents(2)->set_id("n0"); }},
      {"empty id", "agents[1].id is empty", [](auto& r) { r.mutable_agents(1)->set_id(""); }},
      {"unknown target", "target_ids[0] 'zz' is not the id of any agent", [](auto& r) { r.set_target_ids(0, "zz"); }},
      {"target twice", "target_ids[1] 't' is listed twice", [](auto& r) { r.add_target_ids("t"); }},
      {"too many samples", "samples_per_target: 101 is outside 0 .. 100", [](auto& r) { r.set_samples_per_target(101); }},
      {"negative samples", "samples_per_target: -1", [](auto& r) { r.set_samples_per_target(-1); }},
      {"unknown sampler", "sampler: unknown value 7", [](auto& r) { r.set_sampler(static_cast<v1::Sampler>(7)); }},
      {"ddim steps", "ddim_steps: 500 is outside 2 .. 200", [](auto& r) { r.set_ddim_steps(500); }},
      {"not 5 Hz", "agents[0].timestamps[1] is 0.1 s after the previous one; the model needs 5 Hz",
       [](auto& r) {
         for (int k = 0; k < 15; ++k) r.mutable_agents(0)->add_timestamps(0.1 * k);
       }},
      {"timestamp count", "agents[0].timestamps has 2 entries but history has 15",
       [](auto& r) { r.mutable_agents(0)->add_timestamps(0); r.mutable_agents(0)->add_timestamps(0.2); }},
      {"too many agents", "agents: 257 agents, at most 256 allowed",
       [](auto& r) {
         for (int i = 0; i < 254; ++i) *r.add_agents() = r.agents(1), r.mutable_agents(r.agents_size() - 1)->set_id("x" + std::to_string(i));
       }},
      {"no full history", "no agent has the 15-point history",
       [](auto& r) {
         r.clear_target_ids();
         for (auto& a : *r.mutable_agents())
           while (a.history_size() > 14) a.mutable_history()->RemoveLast();
       }},
  };
  for (const auto& c : cases) {
    v1::PredictRequest r = good;
    c.mutate(r);
    grpc::ClientContext ctx;
    v1::PredictResponse resp;
    auto st = stub_->Predict(&ctx, r, &resp);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << c.name;
    EXPECT_THAT(st.error_message(), HasSubstr(c.want)) << c.name;
  }
  // Timestamps at 5 Hz ending together are fine.
  v1::PredictRequest ok = good;
  for (int k = 0; k < 15; ++k) ok.mutable_agents(0)->add_timestamps(10 + 0.2 * k);
  grpc::ClientContext ctx;
  v1::PredictResponse resp;
  EXPECT_TRUE(stub_->Predict(&ctx, ok, &resp).ok());
}

TEST(ServerLimitsTest, OversizedMessageIsRejected) {
  ServerOptions o = equidiff::testing::LoopbackServerOptions();
  o.max_message_bytes = 16 << 10;
  auto server = StartServer(o);
  std::mt19937 gen(2);
  v1::PredictRequest r = RequestFor(testing::RandomScene(gen, 2), 3, 1, {SamplerKind::kDdim, 5});
  for (int i = 0; i < 200; ++i) *r.add_agents() = r.agents(1), r.mutable_agents(r.agents_size() - 1)->set_id(std::string(80, 'a' + i % 26) + std::to_string(i));
  grpc::ClientContext ctx;
  v1::PredictResponse resp;
  auto st = Stub(server->port())->Predict(&ctx, r, &resp);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << st.error_message();
}

TEST(ServerLimitsTest, QueueFullIsResourceExhaustedAtOnce) {
  ServerOptions o = equidiff::testing::LoopbackServerOptions();
  o.scheduler.max_queue_size = 1;
  o.scheduler.max_batch_rows = 1;
  o.limits.max_samples = 1000;
  // These calls cannot finish in their 3 s either: with late refusal on, whether one is refused as
  // late (DEADLINE_EXCEEDED) or as queue-full depends on when the step rate is first measured.
  // This test is about the count bound alone (late refusal: ServerAdmissionTest).
  o.scheduler.reject_late = false;
  auto server = StartServer(o);
  std::mt19937 gen(2);
  const auto req = RequestFor(testing::RandomScene(gen, 2), 400, 1, {});  // 400 x 200 steps, 1 row at a time
  std::vector<std::future<grpc::Status>> calls;
  for (int i = 0; i < 6; ++i)
    calls.push_back(std::async(std::launch::async, [&] {
      grpc::ClientContext ctx;
      ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(3));
      v1::PredictResponse resp;
      return Stub(server->port())->Predict(&ctx, req, &resp);
    }));
  int exhausted = 0;
  for (auto& c : calls) {
    auto st = c.get();
    if (st.error_code() == grpc::StatusCode::RESOURCE_EXHAUSTED) {
      ++exhausted;
      EXPECT_THAT(st.error_message(), HasSubstr("queue full"));
    }
  }
  EXPECT_GE(exhausted, 4);  // one running, at most one queued
}

TEST(ServerLimitsTest, DeadlinesInQueueAndDuringDiffusion) {
  ServerOptions o = equidiff::testing::LoopbackServerOptions();
  o.scheduler.max_batch_rows = 1;
  o.limits.max_samples = 1000;
  auto server = StartServer(o);
  auto stub = Stub(server->port());
  std::mt19937 gen(4);
  const auto slow = RequestFor(testing::RandomScene(gen, 2), 1000, 1, {});
  auto first = std::async(std::launch::async, [&] {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::milliseconds(300));
    v1::PredictResponse resp;
    const auto t0 = std::chrono::steady_clock::now();
    auto st = stub->Predict(&ctx, slow, &resp);
    return std::make_pair(st, std::chrono::steady_clock::now() - t0);
  });
  // The first call's one row is in diffusion (it has 300 ms of deadline, 1000 x 200 steps of work).
  ASSERT_TRUE(WaitFor([&] { return MetricValue(*server, "equidiff_active_rows") == 1; }, 1000,
                      std::chrono::milliseconds(1)))
      << "the first call never reached diffusion";
  grpc::ClientContext ctx;  // queued behind the first, expires there
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::milliseconds(100));
  v1::PredictResponse resp;
  auto queued = stub->Predict(&ctx, slow, &resp);
  EXPECT_EQ(queued.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED);
  auto [st, took] = first.get();
  EXPECT_EQ(st.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED);
  EXPECT_LT(took, std::chrono::seconds(2));
  // The server freed the rows: a small request now runs at once.
  grpc::ClientContext ctx2;
  ctx2.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
  EXPECT_TRUE(stub->Predict(&ctx2, RequestFor(testing::RandomScene(gen, 1), 2, 1, {SamplerKind::kDdim, 5}), &resp).ok());
  const std::string want = "code=\"DEADLINE_EXCEEDED\"} 2";
  WaitFor([&] { return server->metrics().Render().find(want) != std::string::npos; }, 100, std::chrono::milliseconds(20));
  EXPECT_THAT(server->metrics().Render(), HasSubstr(want));
}

TEST(ServerCancelTest, ClientCancelStopsTheRequest) {
  ServerOptions o = equidiff::testing::LoopbackServerOptions();
  o.scheduler.max_batch_rows = 1;  // 100 samples then take 100 x 200 steps, far longer than 30 ms
  auto server_ = StartServer(o);
  auto stub_ = Stub(server_->port());
  std::mt19937 gen(4);
  grpc::ClientContext ctx;
  v1::PredictResponse resp;
  bool was_running = false;
  std::chrono::steady_clock::time_point cancelled_at;
  std::thread canceller([&] {  // cancels once the request's one row is in diffusion
    was_running = WaitFor([&] { return MetricValue(*server_, "equidiff_active_rows") == 1; }, 5000,
                          std::chrono::milliseconds(1));
    cancelled_at = std::chrono::steady_clock::now();
    ctx.TryCancel();
  });
  auto st = stub_->Predict(&ctx, RequestFor(testing::RandomScene(gen, 2), 100, 1, {}), &resp);
  canceller.join();
  EXPECT_TRUE(was_running) << "cancelled after 5 s without seeing the request in diffusion";
  EXPECT_EQ(st.error_code(), grpc::StatusCode::CANCELLED);
  EXPECT_LT(std::chrono::steady_clock::now() - cancelled_at, std::chrono::seconds(2));
  // The server noticed and recorded the cancellation.
  WaitFor([&] { return server_->metrics().Render().find("code=\"CANCELLED\"") != std::string::npos; }, 100, std::chrono::milliseconds(20));
  EXPECT_THAT(server_->metrics().Render(), HasSubstr("code=\"CANCELLED\"} 1"));
}

TEST_F(ServerTest, StreamingSnapshotsArriveInOrderThenTheResult) {
  std::mt19937 gen(8);
  Scene s = testing::RandomScene(gen, 3);
  auto req = RequestFor(s, 4, 3, {SamplerKind::kDdim, 50});
  req.set_snapshot_every(10);
  grpc::ClientContext ctx;
  auto reader = stub_->PredictStream(&ctx, req);
  v1::PredictStreamResponse msg;
  std::vector<int> iterations;
  bool got_result = false;
  while (reader->Read(&msg)) {
    ASSERT_FALSE(got_result) << "nothing may follow the result";
    if (msg.has_snapshot()) {
      iterations.push_back(msg.snapshot().iteration());
      ASSERT_EQ(msg.snapshot().targets(0).samples_size(), 4);
    } else {
      got_result = true;
      ExpectSame(msg.result().targets(0), Offline(server_->engine(), s, 4, 3, {SamplerKind::kDdim, 50}));
    }
  }
  EXPECT_TRUE(reader->Finish().ok());
  EXPECT_TRUE(got_result);
  EXPECT_EQ(iterations, (std::vector<int>{10, 20, 30, 40}));
}

TEST_F(ServerTest, ModelInfoHealthAndMetrics) {
  grpc::ClientContext ctx;
  v1::ModelInfo info;
  ASSERT_TRUE(stub_->GetModelInfo(&ctx, {}, &info).ok());
  EXPECT_EQ(info.weights_sha256().size(), 64u);
  EXPECT_THAT(info.config_json(), HasSubstr("\"channels\": 32"));
  // The test server runs the binary's defaults: its precision where this CPU has it, threads from
  // this process's CPU budget, this CPU's kernels.
  const std::string precision = PrecisionName(ResolvePrecision(ServerOptions{}.precision));
  const ThreadSplit threads = DefaultThreadSplit(ReadCpuBudget().usable);
  EXPECT_EQ(ServerOptions{}.precision, Precision::kBf16);
  EXPECT_EQ(info.precision(), precision);
  EXPECT_EQ(info.kernel_isa(), KernelIsaName(SelectedKernelIsa()));
  EXPECT_EQ(info.compute_threads(), threads.compute_threads);
  EXPECT_EQ(info.step_threads(), threads.step_threads);
  auto health = grpc::health::v1::Health::NewStub(
      grpc::CreateChannel("127.0.0.1:" + std::to_string(server_->port()), grpc::InsecureChannelCredentials()));
  grpc::ClientContext hctx;
  grpc::health::v1::HealthCheckResponse h;
  ASSERT_TRUE(health->Check(&hctx, {}, &h).ok());
  EXPECT_EQ(h.status(), grpc::health::v1::HealthCheckResponse::SERVING);
  httplib::Client http("127.0.0.1", server_->metrics_port());
  auto res = http.Get("/metrics");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200);
  EXPECT_THAT(res->body, HasSubstr("equidiff_requests_total{method=\"GetModelInfo\",code=\"OK\"} 1"));
  EXPECT_THAT(res->body, HasSubstr("equidiff_queue_depth 0"));
  EXPECT_THAT(res->body, HasSubstr(absl::StrCat("equidiff_engine_info{precision=\"", precision, "\",kernel_isa=\"",
                                                KernelIsaName(SelectedKernelIsa()), "\",compute_threads=\"",
                                                threads.compute_threads, "\",step_threads=\"", threads.step_threads,
                                                "\"} 1")));
}

// Sends `req` from its own thread and returns once its rows are in diffusion (`rows` active rows
// on the metrics endpoint), however slow this machine is right now; the test keeps the future.
std::future<grpc::Status> PredictUntilInDiffusion(InferenceServer& server, v1::PredictRequest req, int rows) {
  const int port = server.port();
  auto call = std::async(std::launch::async, [port, req = std::move(req)] {
    grpc::ClientContext ctx;
    v1::PredictResponse resp;
    return Stub(port)->Predict(&ctx, req, &resp);
  });
  const std::string active = "equidiff_active_rows " + std::to_string(rows);
  WaitFor([&] { return server.metrics().Render().find(active) != std::string::npos; }, 500,
          std::chrono::milliseconds(10));
  return call;
}

TEST(ServerShutdownTest, DrainsWhileBusyGoesNotServingAndRefusesNewCalls) {
  ServerOptions o = equidiff::testing::LoopbackServerOptions();
  o.scheduler.max_batch_rows = 4;  // 100 samples: 25 waves of 200 steps, still running at shutdown
  auto server = StartServer(o);
  const int port = server->port();
  std::mt19937 gen(6);
  const auto req = RequestFor(testing::RandomScene(gen, 2), 100, 1, {});
  auto busy = PredictUntilInDiffusion(*server, req, 4);
  ASSERT_THAT(server->metrics().Render(), HasSubstr("equidiff_active_rows 4")) << "the request never reached diffusion";
  auto health = grpc::health::v1::Health::NewStub(
      grpc::CreateChannel("127.0.0.1:" + std::to_string(port), grpc::InsecureChannelCredentials()));
  auto stopping = std::async(std::launch::async, [&] { server->Shutdown(std::chrono::seconds(20)); });
  // Health flips to NOT_SERVING first; every answer until then must still come (it is draining).
  grpc::Status hs;
  grpc::health::v1::HealthCheckResponse h;
  WaitFor([&] {
    grpc::ClientContext hctx;
    hs = health->Check(&hctx, {}, &h);
    return !hs.ok() || h.status() == grpc::health::v1::HealthCheckResponse::NOT_SERVING;
  }, 2000, std::chrono::milliseconds(5));
  ASSERT_TRUE(hs.ok()) << "health must answer while draining: " << hs.error_message();
  EXPECT_EQ(h.status(), grpc::health::v1::HealthCheckResponse::NOT_SERVING);
  // New calls are refused a moment after health flips: a request with no agents, refused as
  // UNAVAILABLE before it is parsed once the server stops serving (INVALID_ARGUMENT while it
  // serves), shows when, and starts no work.
  ASSERT_TRUE(WaitFor([&] {
    grpc::ClientContext pctx;
    v1::PredictResponse presp;
    return Stub(port)->Predict(&pctx, v1::PredictRequest(), &presp).error_code() == grpc::StatusCode::UNAVAILABLE;
  }, 2000, std::chrono::milliseconds(5))) << "new calls were not refused within 10 s of the shutdown";
  grpc::ClientContext ctx;
  v1::PredictResponse resp;
  auto late = Stub(port)->Predict(&ctx, req, &resp);
  EXPECT_EQ(late.error_code(), grpc::StatusCode::UNAVAILABLE);
  EXPECT_TRUE(busy.get().ok());  // the running request was allowed to finish
  stopping.get();
}

TEST(ServerStartTest, ServesTheShippedWeights) {
  ServerOptions o = equidiff::testing::LoopbackServerOptions();
  o.address = "127.0.0.1:0";
  auto s = InferenceServer::Start(EQUIDIFF_SHIPPED_WEIGHTS, o);
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ((*s)->engine().config().channels, 128);
  std::mt19937 gen(1);
  grpc::ClientContext ctx;
  v1::PredictResponse resp;
  auto st = Stub((*s)->port())->Predict(&ctx, RequestFor(testing::RandomScene(gen, 3), 4, 1, {SamplerKind::kDdim, 5}), &resp);
  ASSERT_TRUE(st.ok()) << st.error_message();
  // A trained model predicts forward motion: the 5 s mean is ahead of the target, not behind.
  const auto& h = resp.targets(0);
  EXPECT_GT(h.steps(24).mean().y() - 0.0, 20.0);
}

TEST(ServerStartTest, RefusesBadWeights) {
  ServerOptions o = equidiff::testing::LoopbackServerOptions();
  o.address = "127.0.0.1:0";
  auto s = InferenceServer::Start("/nonexistent/w.safetensors", o);
  EXPECT_FALSE(s.ok());
  EXPECT_THAT(std::string(s.status().message()), HasSubstr("cannot open"));
}

// Admission (issue 12, rows 4 and 5): a row limit per request, small requests share the batch
// with huge ones, and a call that cannot finish in time is refused at once, not mid-diffusion.
TEST(ServerAdmissionTest, RowLimitIsResourceExhaustedNamingTheFlag) {
  ServerOptions o = equidiff::testing::LoopbackServerOptions();
  o.scheduler.max_request_rows = 50;
  auto server = StartServer(o);
  std::mt19937 gen(2);
  grpc::ClientContext ctx;
  v1::PredictResponse resp;
  auto st = Stub(server->port())->Predict(&ctx, RequestFor(testing::RandomScene(gen, 2), 51, 1, {}), &resp);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_THAT(st.error_message(), HasSubstr("51 sample rows (1 targets x 51 samples), more than --max_request_rows=50"));
  grpc::ClientContext ctx2;
  EXPECT_TRUE(Stub(server->port())->Predict(&ctx2, RequestFor(testing::RandomScene(gen, 2), 50, 1, {SamplerKind::kDdim, 5}), &resp).ok());
}

TEST(ServerAdmissionTest, SmallRequestIsNotStuckBehindAHugeOne) {
  ServerOptions o = equidiff::testing::LoopbackServerOptions();
  o.scheduler.max_batch_rows = 4;  // the huge request alone would fill 100 waves of 200 steps
  o.limits.max_samples = 1000;
  auto server = StartServer(o);
  const int port = server->port();
  std::mt19937 gen(4);
  auto big = PredictUntilInDiffusion(*server, RequestFor(testing::RandomScene(gen, 2), 400, 1, {}), 4);
  const Scene small_scene = testing::RandomScene(gen, 1);
  grpc::ClientContext ctx;
  v1::PredictResponse resp;
  auto st = Stub(port)->Predict(&ctx, RequestFor(small_scene, 1, 3, {SamplerKind::kDdim, 5}), &resp);
  ASSERT_TRUE(st.ok()) << st.error_message();
  // It ran beside the huge one (which still has most of its rows to go), with its solo result.
  EXPECT_EQ(big.wait_for(std::chrono::seconds(0)), std::future_status::timeout);
  ExpectSame(resp.targets(0), Offline(server->engine(), small_scene, 1, 3, {SamplerKind::kDdim, 5}));
  server->Shutdown(std::chrono::milliseconds(0));
  big.get();
}

TEST(ServerAdmissionTest, CallThatCannotFinishInTimeIsRefusedAtAdmission) {
  ServerOptions o = equidiff::testing::LoopbackServerOptions();
  o.scheduler.max_batch_rows = 4;
  o.limits.max_samples = 1000;
  auto server = StartServer(o);
  const int port = server->port();
  std::mt19937 gen(5);
  // 80,000 row-steps ahead.
  auto big = PredictUntilInDiffusion(*server, RequestFor(testing::RandomScene(gen, 2), 400, 1, {}), 4);
  // Admission estimates once a row count has StepTimes::kMinSteps steps; the step histogram
  // counts each step on the compute thread just before admission records it, so one step more
  // than that means admission has its estimate.
  ASSERT_TRUE(WaitFor([&] { return MetricValue(*server, "equidiff_step_seconds_count") > StepTimes::kMinSteps; },
                      1000, std::chrono::milliseconds(5)))
      << "fewer than " << StepTimes::kMinSteps + 1 << " steps in 5 s";
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::milliseconds(100));
  v1::PredictResponse resp;
  // 400 rows in 4-row waves: 100 x 200 iterations, far more than 100 ms at any step rate here.
  auto st = Stub(port)->Predict(&ctx, RequestFor(testing::RandomScene(gen, 2), 400, 1, {}), &resp);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED);
  EXPECT_THAT(st.error_message(), HasSubstr("cannot finish before the deadline: estimated"));
  server->Shutdown(std::chrono::milliseconds(0));
  big.get();
}

// Frame-independent sampling (issue 12, row 12): noise is drawn in a frame fixed to the target,
// so the same traffic in a rotated and translated map frame gets the same samples.
TEST_F(ServerTest, RotatedAndTranslatedTrafficGetsTheSameSamples) {
  std::mt19937 gen(21);
  const Scene s = testing::RandomScene(gen, 5, {300, -40});
  const Point shift{4.5e5, 3.7e6};  // a UTM-like frame
  for (double angle : {0.7, 2.9, -1.9}) {
    Scene moved = testing::RotateScene(s, angle);
    for (auto* track : {&moved.target}) for (Point& p : *track) p = {p.x + shift.x, p.y + shift.y};
    for (auto& n : moved.neighbours) for (Point& p : n) p = {p.x + shift.x, p.y + shift.y};
    for (SamplerSpec sampler : {SamplerSpec{SamplerKind::kDdim, 10}, SamplerSpec{}}) {
      v1::PredictResponse a, b;
      grpc::ClientContext ca, cb;
      ASSERT_TRUE(stub_->Predict(&ca, RequestFor(s, 5, 4, sampler), &a).ok());
      ASSERT_TRUE(stub_->Predict(&cb, RequestFor(moved, 5, 4, sampler), &b).ok());
      ASSERT_EQ(a.targets(0).samples_size(), 5);
      ASSERT_EQ(b.targets(0).samples_size(), 5);
      double worst = 0;
      for (int i = 0; i < 5; ++i)
        for (int t = 0; t < 25; ++t) {
          const auto& p = a.targets(0).samples(i).points(t);
          const auto& q = b.targets(0).samples(i).points(t);
          const Point back = testing::Rotate({q.x() - shift.x, q.y() - shift.y}, -angle);
          worst = std::max({worst, std::abs(back.x - p.x()), std::abs(back.y - p.y())});
        }
      EXPECT_LT(worst, 2e-3) << "angle " << angle << " (metres; world-frame noise differs by metres)";
    }
  }
}

// Streams (issue 12, rows 3 and 8) and the active-rows gauge (row 8).
// A stream of one target x 500 samples, a snapshot every iteration (~250 kB each), never read.
v1::PredictRequest BigStream(std::mt19937& gen) {
  auto req = RequestFor(testing::RandomScene(gen, 3), 500, 1, {SamplerKind::kDdim, 100});
  req.set_snapshot_every(1);
  return req;
}

TEST(ServerStreamTest, StreamNobodyReadsHoldsBoundedMemory) {
  ServerOptions o = equidiff::testing::LoopbackServerOptions();
  o.limits.max_samples = 1000;
  o.scheduler.max_batch_rows = 512;  // a stream runs in one batch
  auto server = StartServer(o);
  std::mt19937 gen(12);
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
  auto reader = Stub(server->port())->PredictStream(&ctx, BigStream(gen));
  // Wait until the server has computed every iteration (100 snapshots, ~25 MB if all were kept).
  WaitFor([&] { return MetricValue(*server, "equidiff_samples_total") >= 500; }, 1000, std::chrono::milliseconds(10));
  ASSERT_EQ(MetricValue(*server, "equidiff_samples_total"), 500);
  const double held = MetricValue(*server, "equidiff_stream_buffered_bytes");
  EXPECT_GT(held, 0);
  EXPECT_LT(held, 6e6) << "bytes held for a client that does not read";
  EXPECT_GT(MetricValue(*server, "equidiff_stream_snapshots_dropped_total"), 20);
  ctx.TryCancel();
  reader->Finish();
  WaitFor([&] { return MetricValue(*server, "equidiff_stream_buffered_bytes") == 0; }, 200, std::chrono::milliseconds(10));
  EXPECT_EQ(MetricValue(*server, "equidiff_stream_buffered_bytes"), 0);
}

TEST(ServerStreamTest, StreamNobodyReadsCountsAsDeadlineExceededNotOk) {
  ServerOptions o = equidiff::testing::LoopbackServerOptions();
  o.limits.max_samples = 1000;
  o.scheduler.max_batch_rows = 512;
  auto server = StartServer(o);
  std::mt19937 gen(13);
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::milliseconds(1500));
  auto reader = Stub(server->port())->PredictStream(&ctx, BigStream(gen));
  const std::string want = "equidiff_requests_total{method=\"PredictStream\",code=\"DEADLINE_EXCEEDED\"} 1";
  WaitFor([&] { return server->metrics().Render().find(want) != std::string::npos; }, 500, std::chrono::milliseconds(10));
  EXPECT_THAT(server->metrics().Render(), HasSubstr(want));
  EXPECT_THAT(server->metrics().Render(), ::testing::Not(HasSubstr("method=\"PredictStream\",code=\"OK\"")));
  reader->Finish();
}

TEST(ServerMetricsTest, ActiveRowsReturnToZeroAndSumOverComputeThreads) {
  ServerOptions o = equidiff::testing::LoopbackServerOptions();
  o.compute_threads = 2;
  o.scheduler.max_batch_rows = 64;
  o.scheduler.max_queue_delay_ms = 0;
  o.limits.max_samples = 1000;
  auto server = StartServer(o);
  const int port = server->port();
  std::mt19937 gen(14);
  grpc::ClientContext first_ctx;
  auto first = std::async(std::launch::async, [&] {  // 10 waves of 64 DDPM rows: one thread busy
    v1::PredictResponse resp;
    return Stub(port)->Predict(&first_ctx, RequestFor(testing::RandomScene(gen, 2), 640, 1, {}), &resp);
  });
  WaitFor([&] { return MetricValue(*server, "equidiff_active_rows") >= 64; }, 1000, std::chrono::milliseconds(2));
  auto second = std::async(std::launch::async, [&] {  // the idle thread takes this one
    grpc::ClientContext ctx;
    v1::PredictResponse resp;
    return Stub(port)->Predict(&ctx, RequestFor(testing::RandomScene(gen, 2), 64, 2, {}), &resp);
  });
  // Both threads busy: the gauge is their sum (one thread's 64 rows would overwrite the other's).
  double most = 0;
  for (int i = 0; i < 1000 && most < 128; ++i) {
    most = std::max(most, MetricValue(*server, "equidiff_active_rows"));
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  EXPECT_EQ(most, 128);
  EXPECT_TRUE(second.get().ok());
  first_ctx.TryCancel();
  EXPECT_EQ(first.get().error_code(), grpc::StatusCode::CANCELLED);
  WaitFor([&] { return MetricValue(*server, "equidiff_active_rows") == 0; }, 500, std::chrono::milliseconds(2));
  EXPECT_EQ(MetricValue(*server, "equidiff_active_rows"), 0);
}

// Snapshots (issue 12, row 10): every snapshot holds every sample, even when the stream
// shares a busy batch; a stream larger than a batch is refused, naming the limit.
TEST(ServerStreamTest, EverySnapshotHoldsEverySampleBesideABusyRequest) {
  ServerOptions o = equidiff::testing::LoopbackServerOptions();
  o.scheduler.max_batch_rows = 8;
  o.limits.max_samples = 1000;
  auto server = StartServer(o);
  const int port = server->port();
  std::mt19937 gen(15);
  // Keeps all 8 rows busy.
  auto big = PredictUntilInDiffusion(*server, RequestFor(testing::RandomScene(gen, 2), 400, 1, {}), 8);
  const Scene s = testing::RandomScene(gen, 3);
  auto req = RequestFor(s, 6, 3, {SamplerKind::kDdim, 50});
  req.set_snapshot_every(5);
  grpc::ClientContext ctx;
  auto reader = Stub(port)->PredictStream(&ctx, req);
  v1::PredictStreamResponse msg;
  int snapshots = 0;
  bool got_result = false;
  while (reader->Read(&msg)) {
    if (msg.has_snapshot()) {
      ++snapshots;
      EXPECT_EQ(msg.snapshot().targets(0).samples_size(), 6) << "iteration " << msg.snapshot().iteration();
    } else {
      got_result = true;
      ExpectSame(msg.result().targets(0), Offline(server->engine(), s, 6, 3, {SamplerKind::kDdim, 50}));
    }
  }
  EXPECT_TRUE(reader->Finish().ok());
  EXPECT_TRUE(got_result);
  EXPECT_EQ(snapshots, 9);
  grpc::ClientContext too_big;
  auto big_stream = Stub(port)->PredictStream(&too_big, RequestFor(s, 9, 3, {SamplerKind::kDdim, 50}));
  while (big_stream->Read(&msg)) {
  }
  const grpc::Status st = big_stream->Finish();
  EXPECT_EQ(st.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_THAT(st.error_message(), HasSubstr("--max_batch_rows=8"));
  server->Shutdown(std::chrono::milliseconds(0));
  big.get();
}

}  // namespace
}  // namespace equidiff::server
