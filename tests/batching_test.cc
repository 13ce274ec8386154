// Batching invariance: a scene's samples are bit-identical whether computed alone or in a
// batch with other scenes at other step indices and samplers. Also: the diffusion loop makes
// no heap allocation (malloc is wrapped at link time and counted while stepping).
#include <algorithm>
#include <cstdlib>
#include <memory>
#include <random>
#include <string>

#include "equidiff/kernel_isa.h"
#include "gtest/gtest.h"
#include "support/malloc_counter.h"
#include "support/test_scenes.h"

namespace equidiff {
namespace {

std::vector<Point> Flatten(const JobResult& r) {
  std::vector<Point> out;
  for (const auto& s : r.samples) out.insert(out.end(), s.begin(), s.end());
  return out;
}

SampleJob Job(Scene scene, int samples, uint64_t seed, SamplerSpec sampler) {
  SampleJob job;
  job.scene = std::move(scene);
  job.num_samples = samples;
  job.seed = seed;
  job.sampler = sampler;
  return job;
}

bool BitEqual(const std::vector<Point>& a, const std::vector<Point>& b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i)
    if (a[i].x != b[i].x || a[i].y != b[i].y) return false;
  return true;
}

// The ctest runs of this file under EQUIDIFF_KERNELS (tests/CMakeLists.txt) must really run that
// version of the kernels, or they would test the default one again.
TEST(KernelIsaTest, IsTheVersionTheEnvironmentAsksFor) {
  const char* asked = std::getenv("EQUIDIFF_KERNELS");
  if (asked == nullptr) GTEST_SKIP() << "EQUIDIFF_KERNELS not set: the best version for this CPU";
  const std::string name = asked;
  __builtin_cpu_init();
  const bool has = name == "baseline" || (name == "avx2" && __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma")) ||
                   (name == "avx512f" && __builtin_cpu_supports("avx512f"));
  if (!has) GTEST_SKIP() << "this CPU has no " << name;
  EXPECT_EQ(KernelIsaName(SelectedKernelIsa()), name);
}

// Every test below runs on the fixture weights.
class BatchingTest : public ::testing::Test {
 protected:
  void SetUp() override {
    engine = testing::LoadFixtureEngine();
    ASSERT_NE(engine, nullptr);
  }
  std::unique_ptr<Engine> engine;
};

TEST_F(BatchingTest, SamplesAreBitIdenticalAloneAndInAMixedBatch) {
  std::mt19937 gen(3);
  std::vector<SampleJob> jobs;
  for (int j = 0; j < 6; ++j)
    jobs.push_back(Job(testing::RandomScene(gen, j + (j > 3 ? 3 : 0), {100.0 * j, -20.0 * j}), 3 + j, 1000 + j,
                       j % 2 ? SamplerSpec{SamplerKind::kDdim, 10 + 10 * j} : SamplerSpec{}));
  // Small max_rows: rows of later jobs join while earlier ones are mid-diffusion.
  auto mixed = engine->Run(jobs, 7);
  auto wide = engine->Run(jobs, 64);
  auto threaded = engine->Run(jobs, 64, 2);  // each step's rows split across two threads
  ASSERT_TRUE(mixed.ok() && wide.ok() && threaded.ok());
  for (size_t j = 0; j < jobs.size(); ++j) {
    auto alone = engine->Run({jobs[j]}, 1);
    ASSERT_TRUE(alone.ok());
    EXPECT_TRUE(BitEqual(Flatten((*alone)[0]), Flatten((*mixed)[j]))) << "job " << j << " (max_rows 7)";
    EXPECT_TRUE(BitEqual(Flatten((*alone)[0]), Flatten((*wide)[j]))) << "job " << j << " (max_rows 64)";
    EXPECT_TRUE(BitEqual(Flatten((*alone)[0]), Flatten((*threaded)[j]))) << "job " << j << " (2 threads)";
  }
  // Different seeds give different samples (the test above would pass on constant output).
  EXPECT_FALSE(BitEqual(Flatten((*mixed)[0]), Flatten((*mixed)[2])));
}

// The denoiser takes a step's rows in passes of whole scenes up to 32 rows (Denoiser::kChunkRows),
// a larger scene filling passes of its own. Scenes of 13, 13, 45, 13 and 13 rows make passes of
// two whole scenes (26 rows), of 32 rows of the large one, and of its last 13 with the next scene;
// on two threads the rows are split between two parts as well.
TEST_F(BatchingTest, ScenesSplitBetweenPassesGiveTheSameBits) {
  std::mt19937 gen(5);
  std::vector<SampleJob> jobs;
  for (int j = 0; j < 5; ++j)
    jobs.push_back(Job(testing::RandomScene(gen, 2 * j, {30.0 * j, 10.0 * j}), j == 2 ? 45 : 13, 77 + j,
                       {SamplerKind::kDdim, 10}));
  auto one_thread = engine->Run(jobs, 128);
  auto two_threads = engine->Run(jobs, 128, 2);
  ASSERT_TRUE(one_thread.ok()) << one_thread.status();
  ASSERT_TRUE(two_threads.ok()) << two_threads.status();
  for (size_t j = 0; j < jobs.size(); ++j) {
    auto alone = engine->Run({jobs[j]}, 1);
    ASSERT_TRUE(alone.ok());
    EXPECT_TRUE(BitEqual(Flatten((*alone)[0]), Flatten((*one_thread)[j]))) << "job " << j << " (one thread)";
    EXPECT_TRUE(BitEqual(Flatten((*alone)[0]), Flatten((*two_threads)[j]))) << "job " << j << " (two threads)";
  }
}

TEST_F(BatchingTest, DiffusionStepDoesNotAllocate) {
  std::mt19937 gen(9);
  Scene scene = testing::RandomScene(gen, 6);
  auto ctx = engine->Encode(scene);
  Schedule ddpm = DdpmSchedule(engine->config());
  DiffusionBatch batch(engine->params(), 16, 2);  // the thread hand-off must not allocate either
  for (int i = 0; i < 16; ++i) batch.Add({&*ctx, &ddpm, 1, static_cast<uint64_t>(i), nullptr, 0});
  batch.Step();  // warm-up: lets the BLAS library set up its own buffers once
  EXPECT_EQ(testing::MallocsDuring([&] {
              for (int i = 1; i < ddpm.iterations(); ++i) batch.Step();
            }),
            0);
  EXPECT_EQ(batch.finished().size(), 16u);
}

// The server encodes each agent once per request and builds every target's context from those
// encodings. That must give exactly the context of encoding the target's scene alone, or the
// server's samples would stop matching the offline engine's.
bool SameBits(const Matrix& a, const Matrix& b) {
  return a.rows() == b.rows() && a.cols() == b.cols() &&
         std::equal(a.data(), a.data() + a.size(), b.data());
}

TEST_F(BatchingTest, SharedAgentEncodingGivesEachTargetsOwnContextBitForBit) {
  std::mt19937 gen(11);
  // A dense road: 17 agents (one with a 1-point and some with short histories), every agent with
  // a full history a target; large world coordinates, where centring order would matter.
  std::vector<std::vector<Point>> agents;
  for (int a = 0; a < 17; ++a) {
    Scene s = testing::RandomScene(gen, 0, {4.5e5 + 6.0 * a, 3.7e6 + 11.0 * (a % 5)});
    if (a % 6 == 5) s.target.erase(s.target.begin(), s.target.begin() + 10);  // 5 points
    if (a == 16) s.target.erase(s.target.begin(), s.target.end() - 1);         // seen once
    agents.push_back(s.target);
  }
  std::vector<TargetRef> refs;
  std::vector<Scene> scenes;
  for (int a = 0; a < static_cast<int>(agents.size()); ++a) {
    if (static_cast<int>(agents[a].size()) < engine->config().history_len) continue;
    std::vector<std::vector<Point>> candidates;
    std::vector<int> agent_of;
    for (int j = 0; j < static_cast<int>(agents.size()); ++j)
      if (j != a && agents[j].size() >= 2) {
        candidates.push_back(agents[j]);
        agent_of.push_back(j);
      }
    TargetRef ref{a, {}};
    Scene scene{agents[a], {}};
    for (int c : SelectNeighbourIndices(agents[a], candidates, engine->config())) {
      ref.neighbours.push_back(agent_of[c]);
      scene.neighbours.push_back(agents[agent_of[c]]);
    }
    refs.push_back(ref);
    scenes.push_back(scene);
  }
  ASSERT_GE(refs.size(), 10u);
  auto shared = engine->EncodeTargets(agents, refs);
  ASSERT_TRUE(shared.ok()) << shared.status();
  ASSERT_EQ(shared->size(), scenes.size());
  for (size_t t = 0; t < scenes.size(); ++t) {
    auto alone = engine->Encode(scenes[t]);
    ASSERT_TRUE(alone.ok());
    const SceneContext& x = (*shared)[t];
    EXPECT_GT(x.num_neighbours, 0) << "target " << t;
    EXPECT_EQ(x.num_neighbours, alone->num_neighbours) << "target " << t;
    EXPECT_TRUE(SameBits(x.c, alone->c)) << "target " << t;
    EXPECT_TRUE(SameBits(x.history, alone->history)) << "target " << t;
    EXPECT_TRUE(SameBits(x.fuse_in, alone->fuse_in) && SameBits(x.fuse_out, alone->fuse_out)) << "target " << t;
    for (size_t b = 0; b < x.mem_kt.size(); ++b) {
      EXPECT_TRUE(SameBits(x.gates[b], alone->gates[b])) << "target " << t << " block " << b;
      EXPECT_TRUE(SameBits(x.mem_kt[b], alone->mem_kt[b])) << "target " << t << " block " << b;
      EXPECT_TRUE(SameBits(x.mem_z[b], alone->mem_z[b])) << "target " << t << " block " << b;
    }
  }
  // Bad references are errors that name the field.
  auto bad = engine->EncodeTargets(agents, {TargetRef{0, {0}}});
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(bad.status().message().find("targets[0].neighbours[0]"), std::string::npos) << bad.status();
  bad = engine->EncodeTargets(agents, {TargetRef{99, {}}});
  EXPECT_NE(bad.status().message().find("targets[0].agent"), std::string::npos) << bad.status();
  bad = engine->EncodeTargets(agents, {TargetRef{5, {}}});  // 5 points: too short for a target
  EXPECT_NE(bad.status().message().find("targets[0]"), std::string::npos) << bad.status();
}

}  // namespace
}  // namespace equidiff
