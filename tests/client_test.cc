// The client pieces against the real server on loopback: scene JSON parsing (and its bad
// inputs), the SVG writer, and a short load run with zero errors and consistent counts.
#include "support/test_scenes.h"  // Eigen first (see server_test.cc)
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "channel.h"
#include "inference_server.h"
#include "load_test.h"
#include "scene_json.h"
#include "svg_plot.h"

namespace equidiff::client {
namespace {

using ::testing::HasSubstr;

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
    server::ServerOptions o;
    o.address = "127.0.0.1:0";
    auto s = server::InferenceServer::Start(testing::FixtureDir() + "/parity_weights.safetensors", o);
    ASSERT_TRUE(s.ok()) << s.status();
    server_ = std::move(*s);
  }
  std::unique_ptr<server::InferenceServer> server_;
};

TEST_F(ClientServerTest, ShortLoadRunHasZeroErrorsAndConsistentCounts) {
  std::mt19937 gen(3);
  LoadOptions o;
  o.channel = *MakeChannel("127.0.0.1:" + std::to_string(server_->port()));
  for (int i = 0; i < 5; ++i) {
    auto r = SceneFromSample(testing::RandomScene(gen, i), std::vector<Point>(25), "t").request;
    r.set_samples_per_target(4);
    r.set_sampler(v1::SAMPLER_DDIM);
    r.set_ddim_steps(10);
    o.requests.push_back(r);
  }
  o.concurrency = 4;
  o.duration_s = 1.0;
  o.warmup_s = 0.2;
  o.progress = false;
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

}  // namespace
}  // namespace equidiff::client
