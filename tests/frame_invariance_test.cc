// The same samples in any frame, in every precision, through the real server process on the
// shipped weights: real US-101 targets, and the same requests rotated by 37 degrees about a far
// point and shifted by (5e5, -3e6) m (state-plane-sized coordinates). Rotated back, every sample
// point agrees with the original request's within 1e-4 m, with DDPM-200 and DDIM-20, in fp32,
// bf16 and int8 (the server computes in each target's own frame: scene_frame.h). Before, bf16
// moved samples by up to 0.19 m. Among the targets is one that never moved (its frame comes
// from its neighbours).
#include <cmath>
#include <string>
#include <vector>

#include "gtest/gtest.h"
#include "equidiff/data/ngsim_reader.h"
#include "equidiff/data/sample_builder.h"
#include "equidiff/engine.h"
#include "equidiff/v1/equidiff.grpc.pb.h"
#include "grpcpp/grpcpp.h"
#include "scene_json.h"
#include "support/server_process.h"

namespace equidiff {
namespace {

#if defined(__SANITIZE_ADDRESS__)
constexpr int kTargets = 20;  // the sanitizer build is ~10x slower
#else
constexpr int kTargets = 100;
#endif
constexpr double kTolerance = 1e-4;  // metres

// The map's change of frame: rotate by 37 degrees about a far point, then shift.
struct FrameChange {
  double angle = 37.0 * M_PI / 180.0;
  Point pivot{2.0e4, -1.5e4};
  Point shift{5.0e5, -3.0e6};
  Point Apply(Point p) const {
    const double dx = p.x - pivot.x, dy = p.y - pivot.y, c = std::cos(angle), s = std::sin(angle);
    return {pivot.x + c * dx - s * dy + shift.x, pivot.y + s * dx + c * dy + shift.y};
  }
  Point Undo(Point p) const {
    const double dx = p.x - shift.x - pivot.x, dy = p.y - shift.y - pivot.y, c = std::cos(angle), s = std::sin(angle);
    return {pivot.x + c * dx + s * dy, pivot.y - s * dx + c * dy};
  }
};

// kTargets real targets spread over the file, as one-target requests.
std::vector<v1::PredictRequest> RealRequests() {
  auto engine = Engine::Load(EQUIDIFF_SHIPPED_WEIGHTS);
  EXPECT_TRUE(engine.ok()) << engine.status();
  auto rows = data::ReadNgsimFile(EQUIDIFF_NGSIM_SUBSET);
  EXPECT_TRUE(rows.ok()) << rows.status();
  if (!engine.ok() || !rows.ok()) return {};
  data::BuildStats stats;
  const auto samples = data::BuildSamples(*rows, (*engine)->config(), {}, &stats);
  std::vector<v1::PredictRequest> out;
  const size_t step = std::max<size_t>(1, samples.size() / kTargets);
  for (size_t i = 0; i < samples.size() && static_cast<int>(out.size()) < kTargets; i += step) {
    v1::PredictRequest r = client::SceneFromSample(samples[i].scene, samples[i].future, "target").request;
    r.set_seed(1000 + i);
    r.set_return_samples(true);
    out.push_back(std::move(r));
  }
  return out;
}

v1::PredictRequest Moved(v1::PredictRequest r, const FrameChange& f) {
  for (auto& agent : *r.mutable_agents())
    for (auto& p : *agent.mutable_history()) {
      const Point q = f.Apply({p.x(), p.y()});
      p.set_x(q.x);
      p.set_y(q.y);
    }
  return r;
}

// The largest distance between the samples of `a` and those of `b` brought back by `f`.
double LargestDifference(const v1::PredictResponse& a, const v1::PredictResponse& b, const FrameChange& f) {
  double worst = 0;
  EXPECT_EQ(a.targets_size(), b.targets_size());
  for (int t = 0; t < std::min(a.targets_size(), b.targets_size()); ++t) {
    const auto &sa = a.targets(t).samples(), &sb = b.targets(t).samples();
    EXPECT_EQ(sa.size(), sb.size());
    for (int i = 0; i < std::min(sa.size(), sb.size()); ++i)
      for (int k = 0; k < std::min(sa[i].points_size(), sb[i].points_size()); ++k) {
        const Point back = f.Undo({sb[i].points(k).x(), sb[i].points(k).y()});
        worst = std::max(worst, std::hypot(back.x - sa[i].points(k).x(), back.y - sa[i].points(k).y()));
      }
  }
  return worst;
}

class FrameInvarianceTest : public ::testing::TestWithParam<std::string> {};

TEST_P(FrameInvarianceTest, RotatedAndShiftedRequestsGiveTheSameSamples) {
  const std::vector<v1::PredictRequest> requests = RealRequests();
  ASSERT_EQ(static_cast<int>(requests.size()), kTargets);
  testing::ServerProcess server({"--weights=" EQUIDIFF_SHIPPED_WEIGHTS, "--address=127.0.0.1:0", "--metrics_address=",
                                 "--precision=" + GetParam()});
  const int port = server.Port();
  ASSERT_GT(port, 0) << server.Output();
  auto stub = v1::EquiDiff::NewStub(
      grpc::CreateChannel("127.0.0.1:" + std::to_string(port), grpc::InsecureChannelCredentials()));
  const FrameChange change;
  for (const auto& [sampler, steps] : {std::pair(v1::SAMPLER_DDPM, 0), std::pair(v1::SAMPLER_DDIM, 20)}) {
    double worst = 0;
    for (v1::PredictRequest r : requests) {
      r.set_sampler(sampler);
      r.set_ddim_steps(steps);
      v1::PredictResponse original, moved;
      grpc::ClientContext c1, c2;
      ASSERT_TRUE(stub->Predict(&c1, r, &original).ok());
      ASSERT_TRUE(stub->Predict(&c2, Moved(r, change), &moved).ok());
      worst = std::max(worst, LargestDifference(original, moved, change));
    }
    EXPECT_LE(worst, kTolerance) << GetParam() << ", sampler " << sampler;
    std::printf("%s %s: largest difference over %d targets %.3g m\n", GetParam().c_str(),
                sampler == v1::SAMPLER_DDPM ? "DDPM-200" : "DDIM-20", kTargets, worst);
  }
}

INSTANTIATE_TEST_SUITE_P(Precisions, FrameInvarianceTest, ::testing::Values("fp32", "bf16", "int8"));

}  // namespace
}  // namespace equidiff
