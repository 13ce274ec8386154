// Parity: the C++ engine and the PyTorch twin compute the same function. The fixture (weights
// with every parameter random, scenes, and what the twin computed) is written by
// training/tools/make_parity_fixture.py. Tolerance: relative error < 1e-4 (float32 vs float32
// with a different order of summation).
#include "gtest/gtest.h"
#include "support/test_scenes.h"

namespace equidiff {
namespace {

using testing::RelativeError;

class ParityTest : public ::testing::Test {
 protected:
  void SetUp() override {
    fixture_ = testing::LoadFixture();
    EngineOptions options;
    options.world_frame = true;  // the twin computes in the caller's frame
    engine_ = testing::LoadFixtureEngine(options);
    ASSERT_NE(engine_, nullptr);
    scenes_ = testing::FixtureScenes(fixture_);
  }
  nlohmann::json fixture_;
  std::unique_ptr<Engine> engine_;
  std::vector<Scene> scenes_;
};

TEST_F(ParityTest, ContextMatchesTwin) {
  for (size_t i = 0; i < scenes_.size(); ++i) {
    auto ctx = engine_->Encode(scenes_[i]);
    ASSERT_TRUE(ctx.ok()) << ctx.status();
    std::vector<double> got(ctx->c.data(), ctx->c.data() + ctx->c.size());
    auto want = fixture_["scenes"][i]["context"].get<std::vector<double>>();
    EXPECT_LT(RelativeError(got, want), 1e-4) << "scene " << i;
  }
}

TEST_F(ParityTest, DenoiserOutputMatchesTwinAtSeveralSteps) {
  std::vector<SceneContext> ctx;
  for (const auto& s : scenes_) ctx.push_back(*engine_->Encode(s));
  Denoiser denoiser(engine_->params(), 4);
  int checked = 0;
  for (const auto& e : fixture_["denoiser"]) {
    auto y = e["y"].get<std::vector<float>>();
    std::vector<float> eps(y.size());
    DenoiseRow row{&ctx[e["scene"].get<int>()], e["k"].get<int>(), y.data(), eps.data()};
    denoiser.Run(&row, 1);
    std::vector<double> got(eps.begin(), eps.end());
    EXPECT_LT(RelativeError(got, e["eps"].get<std::vector<double>>()), 1e-4)
        << "scene " << e["scene"] << " k " << e["k"];
    ++checked;
  }
  EXPECT_EQ(checked, 15);
}

TEST_F(ParityTest, FullSamplesMatchTwin) {
  for (const auto& run : fixture_["samples"]) {
    SamplerSpec spec;
    spec.kind = run["sampler"] == "ddpm" ? SamplerKind::kDdpm : SamplerKind::kDdim;
    spec.ddim_steps = run["steps"].get<int>();
    std::vector<SampleJob> jobs;
    for (size_t b = 0; b < scenes_.size(); ++b)
      jobs.push_back({scenes_[b], run["num_samples"].get<int>(), run["seed"].get<uint64_t>() + b, spec, NoiseFrame::kWorld});
    auto res = engine_->Run(jobs);
    ASSERT_TRUE(res.ok()) << res.status();
    for (size_t b = 0; b < scenes_.size(); ++b) {
      const Point now = scenes_[b].target.back();
      for (int i = 0; i < jobs[b].num_samples; ++i) {
        // Compare displacements from "now": the model's output, without the world offset.
        std::vector<double> got, want;
        auto ref = run["positions"][b][i].get<std::vector<double>>();
        for (size_t t = 0; t < ref.size() / 2; ++t) {
          got.push_back((*res)[b].samples[i][t].x - now.x);
          got.push_back((*res)[b].samples[i][t].y - now.y);
          want.push_back(ref[2 * t] - now.x);
          want.push_back(ref[2 * t + 1] - now.y);
        }
        EXPECT_LT(RelativeError(got, want), 1e-4) << run["sampler"] << " scene " << b << " sample " << i;
      }
    }
  }
}

}  // namespace
}  // namespace equidiff
