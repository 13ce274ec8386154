// The client pieces against the real server on loopback: scene JSON parsing (and its bad
// inputs), the SVG writer, a short load run with zero errors and consistent counts, the JSON
// report's derived numbers, the HTML page's escaping, address lists (round robin over every
// server) and the --sampler check. client/python/tests compares the HTML page with the JSON.
#include "support/test_scenes.h"  // Eigen first (see server_test.cc)
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "absl/strings/match.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "channel.h"
#include "html_report.h"
#include "ops/inference_server.h"
#include "load_test.h"
#include "request_limits.h"
#include "sampler_flag.h"
#include "scene_json.h"
#include "svg_plot.h"
#include "support/loopback_server_options.h"

namespace equidiff::client {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

TEST(SceneJsonTest, ParsesAgentsTargetsAndTruth) {
  auto s = ParseSceneJson(R"({"agents": [{"id": "a", "history": [[0, 0], [0, 2]]}, {"id": 7, "history": [[1, 1]]}],
                              "target_ids": ["a"], "truth": {"a": [[0, 4], [0, 6]]}})");
  ASSERT_TRUE(s.ok()) << s.status();
  ASSERT_EQ(s->request.agents_size(), 2);
  EXPECT_EQ(s->request.agents(1).id(), "7");
  EXPECT_EQ(s->request.agents(0).history(1).y(), 2);
  EXPECT_EQ(s->request.target_ids(0), "a");
  EXPECT_EQ(s->truth.at("a")[1].y, 6);
  // Round trip.
  auto again = ParseSceneJson(SceneToJson(*s));
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->request.agents(0).history(1).y(), 2);
}

TEST(SceneJsonTest, BadInputsNameTheProblem) {
  struct Case {
    const char* text;
    const char* want;
  } cases[] = {
      {"{", "not valid JSON"},
      {"[]", "must be a JSON object"},
      {"{}", "non-empty 'agents' array"},
      {R"({"agents": [5]})", "agents[0] must be an object"},
      {R"({"agents": [{"history": []}]})", "agents[0].id must be a string"},
      {R"({"agents": [{"id": "a"}]})", "agents[0].history is missing"},
      {R"({"agents": [{"id": "a", "history": [[1]]}]})", "agents[0].history[0] must be [x, y]"},
      {R"({"agents": [{"id": "a", "history": [[1, "x"]]}]})", "agents[0].history[0] must be [x, y]"},
      {R"({"agents": [{"id": "a", "history": [[1, 2]]}], "target_ids": [3]})", "target_ids entries must be strings"},
      {R"({"agents": [{"id": "a", "history": [[1, 2]]}], "truth": {"a": 3}})", "truth.a must be an array"},
  };
  for (const auto& c : cases) {
    auto s = ParseSceneJson(c.text);
    ASSERT_FALSE(s.ok()) << c.text;
    EXPECT_THAT(std::string(s.status().message()), HasSubstr(c.want)) << c.text;
  }
  EXPECT_EQ(ReadSceneJson("/nonexistent.json").status().code(), absl::StatusCode::kNotFound);
}

class ClientServerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    server::ServerOptions o = equidiff::testing::LoopbackServerOptions();
    o.address = "127.0.0.1:0";
    auto s = server::InferenceServer::Start(testing::FixtureDir() + "/parity_weights.safetensors", o);
    ASSERT_TRUE(s.ok()) << s.status();
    server_ = std::move(*s);
  }
  std::unique_ptr<server::InferenceServer> server_;
};

// Options of a load run against `port`: `scenes` random scenes, each a DDIM call of `samples`
// samples and `steps` steps, no progress line.
LoadOptions DdimLoadOptions(int port, uint32_t seed, int scenes, int samples, int steps) {
  std::mt19937 gen(seed);
  LoadOptions o;
  o.channel = *MakeChannel("127.0.0.1:" + std::to_string(port));
  for (int i = 0; i < scenes; ++i) {
    auto r = SceneFromSample(testing::RandomScene(gen, i), std::vector<Point>(25), "t").request;
    r.set_samples_per_target(samples);
    r.set_sampler(v1::SAMPLER_DDIM);
    r.set_ddim_steps(steps);
    o.requests.push_back(r);
  }
  o.progress = false;
  return o;
}

TEST_F(ClientServerTest, ShortLoadRunHasZeroErrorsAndConsistentCounts) {
  LoadOptions o = DdimLoadOptions(server_->port(), 3, 5, 4, 10);
  o.concurrency = 4;
  o.duration_s = 1.0;
  o.warmup_s = 0.2;
  LoadReport r = RunLoad(o);
  EXPECT_GT(r.ok, 10);
  EXPECT_EQ(r.ok, r.completed);
  EXPECT_EQ(r.completed, r.sent);
  EXPECT_EQ(r.by_status.at("0"), r.ok);
  EXPECT_EQ(static_cast<int64_t>(r.latency_ms.size()), r.ok);
  EXPECT_EQ(r.samples, 4 * r.ok);
  auto j = r.ToJson();
  EXPECT_LE(j["latency_ms"]["p50"].get<double>(), j["latency_ms"]["p99"].get<double>());
  EXPECT_THAT(r.ToText(), HasSubstr("latency histogram"));
  // Open loop at a fixed rate sends about rate x duration requests.
  o.rate = 20;
  LoadReport open = RunLoad(o);
  EXPECT_NEAR(static_cast<double>(open.sent), 20.0, 3.0);
  EXPECT_EQ(open.ok, open.completed);
}

// An open-loop run destroys its finished calls while it sends: it once kept every call to the
// end of the run, and the client grew by ~15 MB/s at 870 calls/s (the page faults of that
// growth cost more CPU than the calls, and took it from the server the soak measured).
TEST_F(ClientServerTest, OpenLoopRunsReleaseFinishedCallsWhileSending) {
  LoadOptions o = DdimLoadOptions(server_->port(), 5, 1, 2, 2);
  o.rate = 300;
  o.duration_s = 2.0;
  o.warmup_s = 0;
  const LoadReport report = RunLoad(o);
  ASSERT_GT(report.sent, 300);  // enough calls that holding them all would show
  EXPECT_EQ(report.completed, report.sent);
  // Held at most: those in flight and those finished within one 200 ms release period.
  EXPECT_LT(report.peak_calls_held, report.sent / 3) << report.ToText();
  EXPECT_EQ(report.ToJson()["peak_calls_held"].get<int64_t>(), report.peak_calls_held);
}

TEST_F(ClientServerTest, PredictionPlotHasEveryLayer) {
  std::mt19937 gen(4);
  Scene scene = testing::RandomScene(gen, 3);
  std::vector<Point> truth;
  for (int t = 1; t <= 25; ++t) truth.push_back({scene.target.back().x, scene.target.back().y + 2.0 * t});
  SceneFile file = SceneFromSample(scene, truth, "t");
  v1::PredictRequest req = file.request;
  req.set_samples_per_target(5);
  req.set_sampler(v1::SAMPLER_DDIM);
  req.set_ddim_steps(10);
  req.set_return_samples(true);
  auto stub = v1::EquiDiff::NewStub(grpc::CreateChannel("127.0.0.1:" + std::to_string(server_->port()),
                                                        grpc::InsecureChannelCredentials()));
  grpc::ClientContext ctx;
  v1::PredictResponse resp;
  ASSERT_TRUE(stub->Predict(&ctx, req, &resp).ok());
  Panel panel{"final", &resp.targets(0), {}};
  const std::string svg = RenderSvg(file, "t", {panel});
  EXPECT_THAT(svg, HasSubstr("<svg"));
  EXPECT_EQ(std::count(svg.begin(), svg.end(), '\n') > 10, true);
  size_t lines = 0;
  for (size_t p = svg.find("<polyline"); p != std::string::npos; p = svg.find("<polyline", p + 1)) ++lines;
  EXPECT_EQ(lines, 3u + 5u + 1u + 1u + 1u);  // 3 neighbours, 5 samples, mean, truth, history
  size_t ellipses = 0;
  for (size_t p = svg.find("<ellipse"); p != std::string::npos; p = svg.find("<ellipse", p + 1)) ++ellipses;
  EXPECT_EQ(ellipses, 5u);  // at 1 .. 5 s
  EXPECT_THAT(svg, HasSubstr("stroke-dasharray"));  // ground truth
  EXPECT_EQ(RenderSvg(file, "unknown", {panel}), "");
}


TEST(ChannelTest, AddressListsBecomeOneRoundRobinTarget) {
  EXPECT_EQ(*TargetForAddresses("localhost:50051"), "localhost:50051");
  EXPECT_EQ(*TargetForAddresses("127.0.0.1:1,10.0.0.2:2"), "ipv4:127.0.0.1:1,10.0.0.2:2");
  EXPECT_EQ(*TargetForAddresses("[::1]:1,[::1]:2"), "ipv6:[::1]:1,[::1]:2");
  struct Case {
    const char* addresses;
    const char* want;
  } bad[] = {
      {"", "empty entry"},
      {"127.0.0.1:1,", "empty entry"},
      {"localhost:1,127.0.0.1:2", "entry 'localhost:1'"},
      {"127.0.0.1:1,[::1]:2", "entry '[::1]:2'"},
      {"127.0.0.1,127.0.0.1:2", "entry '127.0.0.1'"},
  };
  for (const auto& c : bad) {
    auto t = TargetForAddresses(c.addresses);
    ASSERT_FALSE(t.ok()) << c.addresses;
    EXPECT_EQ(t.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(std::string(t.status().message()), HasSubstr(c.want)) << c.addresses;
    EXPECT_FALSE(MakeChannel(c.addresses).ok()) << c.addresses;
  }
}

TEST(SamplerFlagTest, OnlyTheImplementedSamplersAreAccepted) {
  EXPECT_EQ(*ParseSampler("ddpm"), v1::SAMPLER_DDPM);
  EXPECT_EQ(*ParseSampler("ddim"), v1::SAMPLER_DDIM);
  for (const char* name : {"", "dim", "DDIM", "ddim ", "euler"}) {
    auto s = ParseSampler(name);
    ASSERT_FALSE(s.ok()) << name;
    EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(std::string(s.status().message()), HasSubstr("--sampler must be ddpm or ddim"));
  }
}

// Finished Predict calls with status OK, from the server's own metrics.
int64_t OkPredicts(server::InferenceServer& s) {
  int64_t n = 0;
  for (absl::string_view line : absl::StrSplit(s.metrics().Render(), '\n'))
    if (absl::StartsWith(line, "equidiff_requests_total{") && absl::StrContains(line, "\"Predict\"") &&
        absl::StrContains(line, "\"OK\""))
      n += std::stoll(std::string(line.substr(line.rfind(' ') + 1)));
  return n;
}

v1::PredictRequest SmallDdimRequest(int seed) {
  std::mt19937 gen(seed);
  auto r = SceneFromSample(testing::RandomScene(gen, 2), std::vector<Point>(25), "t").request;
  r.set_samples_per_target(2);
  r.set_sampler(v1::SAMPLER_DDIM);
  r.set_ddim_steps(2);
  return r;
}

// Every run ends with its last calls' callbacks racing RunLoad's return; a callback that still
// touched the run's state after RunLoad returned crashed the load client once in a soak run
// (closed loop: a replacement sent after in_flight reached 0; the last notify after the unlock).
// Many short runs with many calls in flight make that ending frequent: the old code crashed in
// one of three runs of 150 here, so 400 catch it most of the time, not always.
// It stays a stress test, not an ordered one: the window was between a gRPC thread's last two
// touches of the run (the unlock, then the notify), after in_flight had reached 0, and nothing
// RunLoad or the server shows lies inside it. Forcing it would need a hook in the callback
// between those two touches, which the fixed code (notify under the lock) no longer has; under
// ASan (scripts/test.sh) a touch after return is reported on any run that reaches it.
TEST_F(ClientServerTest, ShortRunsReturnOnlyAfterTheirLastCallback) {
  LoadOptions o;
  o.channel = *MakeChannel("127.0.0.1:" + std::to_string(server_->port()));
  for (int i = 0; i < 4; ++i) o.requests.push_back(SmallDdimRequest(20 + i));
  o.concurrency = 24;
  o.duration_s = 0.02;
  o.warmup_s = 0;
  o.progress = false;
  for (int run = 0; run < 400; ++run) {
    const LoadReport r = RunLoad(o);
    ASSERT_EQ(r.ok, r.completed) << "run " << run;
    ASSERT_EQ(r.completed, r.sent) << "run " << run;
    ASSERT_GT(r.ok, 0) << "run " << run;
    // Every call's ClientContext (which holds the channel) is gone too: had a gRPC thread been
    // left to destroy one, it could drop the channel's last reference and, with it, the
    // completion queue that thread polls (a double free ASan caught in CI).
    ASSERT_EQ(o.channel.use_count(), 1) << "run " << run;
  }
}

// The channel every subcommand uses spreads calls over all listed servers (a pick-first channel
// would send every call to the first).
TEST_F(ClientServerTest, AddressListSpreadsCallsOverEveryServer) {
  server::ServerOptions o = equidiff::testing::LoopbackServerOptions();
  o.address = "127.0.0.1:0";
  auto second = server::InferenceServer::Start(testing::FixtureDir() + "/parity_weights.safetensors", o);
  ASSERT_TRUE(second.ok()) << second.status();
  auto channel = MakeChannel(absl::StrFormat("127.0.0.1:%d,127.0.0.1:%d", server_->port(), (*second)->port()));
  ASSERT_TRUE(channel.ok()) << channel.status();
  ASSERT_TRUE((*channel)->WaitForConnected(std::chrono::system_clock::now() + std::chrono::seconds(10)));
  auto stub = v1::EquiDiff::NewStub(*channel);
  const v1::PredictRequest req = SmallDdimRequest(5);
  int calls = 0;
  // Round robin only uses connected servers: call until both have answered (or give up).
  while (calls < 60 && (OkPredicts(*server_) == 0 || OkPredicts(**second) == 0)) {
    grpc::ClientContext ctx;
    v1::PredictResponse resp;
    ASSERT_TRUE(stub->Predict(&ctx, req, &resp).ok());
    ++calls;
  }
  EXPECT_GT(OkPredicts(*server_), 0) << calls << " calls";
  EXPECT_GT(OkPredicts(**second), 0) << calls << " calls";
  EXPECT_EQ(OkPredicts(*server_) + OkPredicts(**second), calls);
  (*second)->Shutdown(std::chrono::milliseconds(100));
}

// The JSON report's derived numbers agree with its raw counts, and the settings are the run's.
TEST_F(ClientServerTest, LoadReportJsonIsConsistentWithItsCounts) {
  LoadOptions o;
  o.channel = *MakeChannel("127.0.0.1:" + std::to_string(server_->port()));
  o.address = "127.0.0.1:" + std::to_string(server_->port());
  for (int i = 0; i < 3; ++i) o.requests.push_back(SmallDdimRequest(10 + i));
  o.concurrency = 3;
  o.duration_s = 0.8;
  o.warmup_s = 0.1;
  o.progress = false;
  const auto j = RunLoad(o).ToJson();
  ASSERT_GT(j["ok"].get<int64_t>(), 5);
  int64_t hist = 0, timeline = 0;
  for (const auto& c : j["latency_histogram"]["counts"]) hist += c.get<int64_t>();
  EXPECT_EQ(hist, j["ok"].get<int64_t>());
  EXPECT_EQ(j["latency_histogram"]["edges_ms"].size(), j["latency_histogram"]["counts"].size() + 1);
  EXPECT_DOUBLE_EQ(j["latency_histogram"]["edges_ms"].front().get<double>(), j["latency_ms"]["min"].get<double>());
  EXPECT_DOUBLE_EQ(j["latency_histogram"]["edges_ms"].back().get<double>(), j["latency_ms"]["max"].get<double>());
  for (const auto& [code, row] : j["timeline"]["by_status_code"].items()) {
    EXPECT_EQ(row.size(), j["timeline"]["buckets"].get<size_t>());
    for (const auto& n : row) timeline += n.get<int64_t>();
  }
  EXPECT_EQ(timeline, j["completed"].get<int64_t>());
  const double bucket_s = j["timeline"]["bucket_s"].get<double>();
  EXPECT_GE(bucket_s * j["timeline"]["buckets"].get<int>(), 0.8 - 1e-9);
  const auto& st = j["settings"];
  EXPECT_EQ(st["address"], o.address);
  EXPECT_EQ(st["mode"], "closed loop");
  EXPECT_EQ(st["concurrency"], 3);
  EXPECT_EQ(st["scenes"], 3);
  EXPECT_EQ(st["samples_per_target"], 2);
  EXPECT_EQ(st["sampler"], "ddim");
  EXPECT_EQ(st["ddim_steps"], 2);
  EXPECT_LE(j["latency_ms"]["p50"].get<double>(), j["latency_ms"]["p90"].get<double>());
  EXPECT_LE(j["latency_ms"]["p99"].get<double>(), j["latency_ms"]["max"].get<double>());
}

TEST(HtmlReportTest, EscapesTextAndFetchesNothing) {
  LoadReport r;
  r.settings.address = "127.0.0.1:1,<b>&'\"";
  r.settings.mode = "closed loop";
  r.settings.concurrency = 2;
  r.settings.sampler = "ddpm";
  r.window_s = 2;
  r.sent = r.completed = 3;
  r.ok = 2;
  r.by_status = {{"0", 2}, {"4", 1}};
  r.latency_ms = {10, 20};
  r.completions = {{0.5, 0}, {1.5, 0}, {2.5, 4}};
  const std::string page = RenderLoadHtml(nlohmann::json::array({r.ToJson()}));
  EXPECT_THAT(page, HasSubstr("127.0.0.1:1,&lt;b&gt;&amp;&#39;&quot;"));
  EXPECT_THAT(page, Not(HasSubstr("<b>")));
  EXPECT_THAT(page, HasSubstr("DEADLINE_EXCEEDED"));
  for (const char* external : {"src=", "href=", "url(", "@import", "<script", "<link"})
    EXPECT_THAT(page, Not(HasSubstr(external))) << external;
  EXPECT_THAT(page, HasSubstr("data-json=\"/latency_ms/p99\""));
  // Three buckets with calls (two OK, one past the window's end with DEADLINE_EXCEEDED).
  size_t ticks = 0;
  for (size_t p = page.find("class=\"tick\""); p != std::string::npos; p = page.find("class=\"tick\"", p + 1)) ++ticks;
  EXPECT_EQ(ticks, 3u);
  EXPECT_THAT(RenderLoadHtml(nlohmann::json::array()), HasSubstr("No runs"));
}

}  // namespace
}  // namespace equidiff::client

// The soak tells refusals (fast, at admission) from calls that were queued and then refused,
// and from calls that expired after admission, by the server's messages (docs/admission.md).
TEST(ClassifyFailure, TellsRefusalsFromExpiries) {
  using equidiff::client::ClassifyFailure;
  using equidiff::client::FailureKind;
  const auto de = grpc::StatusCode::DEADLINE_EXCEEDED;
  EXPECT_EQ(ClassifyFailure({grpc::StatusCode::RESOURCE_EXHAUSTED, "queue holds 800000 row-steps"}), FailureKind::kRefused);
  EXPECT_EQ(ClassifyFailure({de, "cannot finish before the deadline: estimated 900 ms (...), deadline in 500 ms"}),
            FailureKind::kRefused);
  EXPECT_EQ(ClassifyFailure({de, "cannot finish before the deadline: its 200 iterations need an estimated 700 ms "
                                 "(3.50 ms/step), 400 ms left after 90 ms queued; not started"}),
            FailureKind::kNotStarted);
  EXPECT_EQ(ClassifyFailure({de, "deadline passed while queued"}), FailureKind::kNotStarted);
  EXPECT_EQ(ClassifyFailure({de, "Deadline Exceeded"}), FailureKind::kExpired);
  EXPECT_EQ(ClassifyFailure({grpc::StatusCode::UNAVAILABLE, "connection refused"}), FailureKind::kOther);
  EXPECT_STREQ(equidiff::client::FailureKindName(FailureKind::kNotStarted), "not_started");
}

namespace equidiff::client {
namespace {

// The server's limits, checked before sending, with the status the server would answer.
TEST(RequestLimitsTest, ARequestOverALimitIsRefusedNamingIt) {
  v1::ModelInfo info;
  info.set_max_agents(3);
  info.set_max_samples(50);
  info.set_max_request_rows(100);
  info.set_max_stream_rows(40);
  info.set_max_message_bytes(100000);
  v1::PredictRequest r;
  for (int a = 0; a < 2; ++a) {
    auto* agent = r.add_agents();
    agent->set_id("a" + std::to_string(a));
    for (int i = 0; i < 15; ++i) agent->add_history()->set_x(i);
  }
  r.set_samples_per_target(20);  // 2 targets x 20 = 40 rows: within every limit
  EXPECT_TRUE(CheckAgainstLimits(r, info, /*stream=*/true).ok());
  r.set_samples_per_target(30);  // 60 rows: over the stream's 40, within a call's 100
  EXPECT_TRUE(CheckAgainstLimits(r, info, false).ok());
  EXPECT_THAT(std::string(CheckAgainstLimits(r, info, true).message()), HasSubstr("max_stream_rows is 40"));
  r.set_samples_per_target(51);
  const absl::Status samples = CheckAgainstLimits(r, info, false);
  EXPECT_EQ(samples.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(samples.message()), HasSubstr("samples_per_target: 51 is outside 0 .. 50"));
  r.set_samples_per_target(0);  // the server's default, 20 a target
  r.add_target_ids("a0");
  r.add_target_ids("a1");
  r.add_target_ids("a0");
  r.add_target_ids("a1");
  r.add_target_ids("a0");
  r.add_target_ids("a1");  // 6 x 20 = 120 rows
  const absl::Status rows = CheckAgainstLimits(r, info, false);
  EXPECT_EQ(rows.code(), absl::StatusCode::kResourceExhausted);
  EXPECT_THAT(std::string(rows.message()), HasSubstr("120 sample rows, more than the server's max_request_rows=100"));
  for (int a = 0; a < 2; ++a) r.add_agents()->set_id("b" + std::to_string(a));
  EXPECT_THAT(std::string(CheckAgainstLimits(r, info, false).message()), HasSubstr("agents: 4 agents, at most 3"));
  info.Clear();  // a server that reports no limits: nothing to check
  EXPECT_TRUE(CheckAgainstLimits(r, info, true).ok());
}

}  // namespace
}  // namespace equidiff::client
