// The server applies the weights' spread calibration (docs/calibration.md): GetModelInfo reports
// it, a default request gets the calibrated samples with the statistics computed from them, and
// a request with raw_samples gets the model's samples as the offline engine draws them, bit for bit.
#include <random>

#include "support/test_scenes.h"  // Eigen first
#include "equidiff/calibration.h"
#include "equidiff/safetensors.h"
#include "equidiff/stats.h"
#include "equidiff/v1/equidiff.grpc.pb.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "ops/inference_server.h"
#include "support/scene_request.h"
#include "support/loopback_server_options.h"

namespace equidiff::server {
namespace {

Calibration Example() {
  Calibration c;
  c.horizons_s = {1, 2, 3, 4, 5};
  c.along = {1.5, 1.4, 1.3, 1.2, 1.1};
  c.across = {0.5, 0.6, 0.7, 0.8, 0.9};
  c.note = "calibration_server_test";
  return c;
}

// The parity fixture's weights with Example() in their metadata.
std::string CalibratedWeights() {
  auto file = ReadSafetensors(testing::FixtureDir() + "/parity_weights.safetensors");
  EXPECT_TRUE(file.ok()) << file.status();
  file->metadata["calibration"] = CalibrationJson(Example());
  const std::string path = ::testing::TempDir() + "calibration_server_test.safetensors";
  EXPECT_TRUE(WriteSafetensors(path, file->tensors, file->metadata).ok());
  return path;
}

// DDIM-5, the calibrated samples or (`raw`) the model's.
v1::PredictRequest RequestFor(const Scene& s, int samples, uint64_t seed, bool raw) {
  v1::PredictRequest r = testing::RequestFor(s, samples, seed, {SamplerKind::kDdim, 5});
  r.set_raw_samples(raw);
  return r;
}

TEST(CalibrationServerTest, ReportsAndAppliesTheCalibrationAndRawSamplesAreTheModels) {
  ServerOptions o = equidiff::testing::LoopbackServerOptions();
  o.address = "127.0.0.1:0";
  auto server = InferenceServer::Start(CalibratedWeights(), o);
  ASSERT_TRUE(server.ok()) << server.status();
  auto stub = v1::EquiDiff::NewStub(
      grpc::CreateChannel("127.0.0.1:" + std::to_string((*server)->port()), grpc::InsecureChannelCredentials()));

  {
    grpc::ClientContext ctx;
    v1::ModelInfo info;
    ASSERT_TRUE(stub->GetModelInfo(&ctx, v1::GetModelInfoRequest(), &info).ok());
    auto c = ParseCalibration(info.calibration_json());
    ASSERT_TRUE(c.ok()) << info.calibration_json();
    EXPECT_EQ(c->along, Example().along);
    EXPECT_EQ(c->across, Example().across);
    EXPECT_EQ(c->note, "calibration_server_test");
  }

  std::mt19937 gen(3);
  Scene s = testing::RandomScene(gen, 3, {500, 200});
  const Engine& engine = (*server)->engine();
  Scene scene = s;
  scene.neighbours = SelectNeighbours(s.target, s.neighbours, engine.config());
  auto run = engine.Run({{scene, 8, 4, {SamplerKind::kDdim, 5}}});
  ASSERT_TRUE(run.ok());
  const std::vector<std::vector<Point>> raw = (*run)[0].samples;
  std::vector<std::vector<Point>> calibrated = raw;
  ApplyCalibration(Example(), s.target, 0.2, &calibrated);

  for (bool want_raw : {true, false}) {
    grpc::ClientContext ctx;
    v1::PredictResponse resp;
    auto st = stub->Predict(&ctx, RequestFor(s, 8, 4, want_raw), &resp);
    ASSERT_TRUE(st.ok()) << st.error_message();
    const auto& t = resp.targets(0);
    const auto& want = want_raw ? raw : calibrated;
    ASSERT_EQ(t.samples_size(), 8);
    for (int i = 0; i < 8; ++i)
      for (int k = 0; k < 25; ++k) {
        ASSERT_EQ(t.samples(i).points(k).x(), want[i][k].x) << (want_raw ? "raw" : "calibrated") << " sample " << i;
        ASSERT_EQ(t.samples(i).points(k).y(), want[i][k].y);
      }
    // The statistics are those of the returned samples.
    const auto stats = ComputeStepStats(want, HeadingOf(s.target), 0.2);
    for (int k : {4, 24}) {
      EXPECT_DOUBLE_EQ(t.steps(k).ellipse95().semi_major(), stats[k].semi_major);
      EXPECT_DOUBLE_EQ(t.steps(k).along_track_std(), stats[k].along_std);
      EXPECT_DOUBLE_EQ(t.steps(k).distance_p90(), stats[k].p90);
    }
  }
  // The calibration changed something (else the test above proves nothing).
  EXPECT_NE(raw[0][24].x, calibrated[0][24].x);
}

}  // namespace
}  // namespace equidiff::server
