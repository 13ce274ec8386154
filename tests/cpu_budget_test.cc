// The server's default thread counts: CPUs from the affinity mask capped by the cgroup CPU
// quota (v1 and v2 files, quotas on ancestors), read from made-up cgroup trees.
#include "ops/cpu_budget.h"

#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>

#include "gtest/gtest.h"

namespace equidiff::server {
namespace {

namespace fs = std::filesystem;

class CgroupTree : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = fs::temp_directory_path() / ("cpu_budget_test_" + std::to_string(getpid()) + "_" +
                                         ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(root_);
    fs::create_directories(root_ / "sys");
  }
  void TearDown() override { fs::remove_all(root_); }

  void Write(const std::string& rel, const std::string& text) {
    const fs::path p = root_ / rel;
    fs::create_directories(p.parent_path());
    std::ofstream(p) << text;
  }
  CgroupPaths Paths() const { return {(root_ / "self_cgroup").string(), (root_ / "sys").string()}; }

  fs::path root_;
};

TEST_F(CgroupTree, V2QuotaOfOwnCgroup) {
  Write("self_cgroup", "0::/kubepods/pod1/ctr\n");
  Write("sys/kubepods/pod1/ctr/cpu.max", "250000 100000\n");
  ASSERT_TRUE(CgroupCpuQuota(Paths()).has_value());
  EXPECT_DOUBLE_EQ(*CgroupCpuQuota(Paths()), 2.5);
  const CpuBudget b = ReadCpuBudget(64, Paths());
  EXPECT_EQ(b.affinity_cpus, 64);
  EXPECT_EQ(b.usable, 2);  // 2.5 CPUs rounded down: a third thread would be throttled
  EXPECT_EQ(Describe(b), "2 CPUs (affinity 64, cgroup quota 2.50)");
}

TEST_F(CgroupTree, V2TightestAncestorWins) {
  Write("self_cgroup", "0::/a/b\n");
  Write("sys/a/b/cpu.max", "max 100000\n");
  Write("sys/a/cpu.max", "400000 100000\n");
  Write("sys/cpu.max", "800000 100000\n");
  EXPECT_DOUBLE_EQ(*CgroupCpuQuota(Paths()), 4.0);
  EXPECT_EQ(ReadCpuBudget(16, Paths()).usable, 4);
}

TEST_F(CgroupTree, V2WithoutQuota) {
  Write("self_cgroup", "0::/\n");
  Write("sys/cpu.max", "max 100000\n");
  EXPECT_FALSE(CgroupCpuQuota(Paths()).has_value());
  EXPECT_EQ(ReadCpuBudget(6, Paths()).usable, 6);
  EXPECT_EQ(Describe(ReadCpuBudget(6, Paths())), "6 CPUs (affinity 6, cgroup quota none)");
}

TEST_F(CgroupTree, V1CfsQuota) {
  Write("self_cgroup", "4:memory:/x\n3:cpu,cpuacct:/docker/abc\n0::/\n");
  Write("sys/cpu,cpuacct/docker/abc/cpu.cfs_quota_us", "150000\n");
  Write("sys/cpu,cpuacct/docker/abc/cpu.cfs_period_us", "100000\n");
  EXPECT_DOUBLE_EQ(*CgroupCpuQuota(Paths()), 1.5);
  EXPECT_EQ(ReadCpuBudget(8, Paths()).usable, 1);
}

TEST_F(CgroupTree, V1UnlimitedIsMinusOne) {
  Write("self_cgroup", "1:cpu:/\n");
  Write("sys/cpu/cpu.cfs_quota_us", "-1\n");
  Write("sys/cpu/cpu.cfs_period_us", "100000\n");
  EXPECT_FALSE(CgroupCpuQuota(Paths()).has_value());
}

TEST_F(CgroupTree, QuotaBelowOneCpuStillGivesOneThread) {
  Write("self_cgroup", "0::/small\n");
  Write("sys/small/cpu.max", "50000 100000\n");
  EXPECT_EQ(ReadCpuBudget(4, Paths()).usable, 1);
}

TEST_F(CgroupTree, UnreadableOrMalformedFilesMeanNoQuota) {
  EXPECT_FALSE(CgroupCpuQuota(Paths()).has_value());  // no /proc/self/cgroup at all
  Write("self_cgroup", "garbage\n0::/g\n");
  Write("sys/g/cpu.max", "lots 0\n");
  EXPECT_FALSE(CgroupCpuQuota(Paths()).has_value());
}

TEST(CpuBudget, ThisProcessHasAtLeastOneCpu) {
  const CpuBudget b = ReadCpuBudget();
  EXPECT_GE(b.affinity_cpus, 1);
  EXPECT_GE(b.usable, 1);
  EXPECT_LE(b.usable, b.affinity_cpus);
}

TEST(ThreadSplit, OneBatchOnEveryCpuUpToEightThenMoreBatches) {
  EXPECT_EQ(DefaultThreadSplit(1).compute_threads, 1);
  EXPECT_EQ(DefaultThreadSplit(1).step_threads, 1);
  EXPECT_EQ(DefaultThreadSplit(2).compute_threads, 1);
  EXPECT_EQ(DefaultThreadSplit(2).step_threads, 2);
  EXPECT_EQ(DefaultThreadSplit(8).step_threads, 8);
  EXPECT_EQ(DefaultThreadSplit(64).compute_threads, 8);
  EXPECT_EQ(DefaultThreadSplit(64).step_threads, 8);
  EXPECT_EQ(DefaultThreadSplit(12).compute_threads, 2);
  EXPECT_EQ(DefaultThreadSplit(12).step_threads, 6);
  EXPECT_EQ(DefaultThreadSplit(9).compute_threads * DefaultThreadSplit(9).step_threads, 8);  // never oversubscribed
}

}  // namespace
}  // namespace equidiff::server
