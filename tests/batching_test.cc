// Batching invariance: a scene's samples are bit-identical whether computed alone or in a
// batch with other scenes at other step indices and samplers. Also: the diffusion loop makes
// no heap allocation (malloc is wrapped at link time and counted while stepping).
#include <atomic>
#include <cstdlib>
#include <random>

#include "gtest/gtest.h"
#include "support/test_scenes.h"

extern "C" void* __real_malloc(size_t size);
static std::atomic<bool> g_counting{false};
static std::atomic<long> g_mallocs{0};
extern "C" void* __wrap_malloc(size_t size) {
  if (g_counting.load(std::memory_order_relaxed)) g_mallocs.fetch_add(1, std::memory_order_relaxed);
  return __real_malloc(size);
}

namespace equidiff {
namespace {

std::vector<Point> Flatten(const JobResult& r) {
  std::vector<Point> out;
  for (const auto& s : r.samples) out.insert(out.end(), s.begin(), s.end());
  return out;
}

bool BitEqual(const std::vector<Point>& a, const std::vector<Point>& b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i)
    if (a[i].x != b[i].x || a[i].y != b[i].y) return false;
  return true;
}

TEST(BatchingTest, SamplesAreBitIdenticalAloneAndInAMixedBatch) {
  auto engine = testing::LoadFixtureEngine();
  ASSERT_NE(engine, nullptr);
  std::mt19937 gen(3);
  std::vector<SampleJob> jobs;
  for (int j = 0; j < 6; ++j) {
    SampleJob job;
    job.scene = testing::RandomScene(gen, j + (j > 3 ? 3 : 0), {100.0 * j, -20.0 * j});
    job.num_samples = 3 + j;
    job.seed = 1000 + j;
    job.sampler = j % 2 ? SamplerSpec{SamplerKind::kDdim, 10 + 10 * j} : SamplerSpec{};
    jobs.push_back(job);
  }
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

TEST(BatchingTest, DiffusionStepDoesNotAllocate) {
  auto engine = testing::LoadFixtureEngine();
  ASSERT_NE(engine, nullptr);
  std::mt19937 gen(9);
  Scene scene = testing::RandomScene(gen, 6);
  auto ctx = engine->Encode(scene);
  Schedule ddpm = DdpmSchedule(engine->config());
  DiffusionBatch batch(engine->params(), 16, 2);  // the thread hand-off must not allocate either
  for (int i = 0; i < 16; ++i) batch.Add({&*ctx, &ddpm, 1, static_cast<uint64_t>(i), nullptr, 0});
  batch.Step();  // warm-up: lets the BLAS library set up its own buffers once
  g_mallocs = 0;
  g_counting = true;
  for (int i = 1; i < ddpm.iterations(); ++i) batch.Step();
  g_counting = false;
  EXPECT_EQ(g_mallocs.load(), 0);
  EXPECT_EQ(batch.finished().size(), 16u);
}

}  // namespace
}  // namespace equidiff
