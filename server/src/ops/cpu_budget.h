// How many CPUs this process may really use: the CPUs of its affinity mask, capped by the CPU
// quota of its cgroup (a container limited to 2 CPUs on a 64-core host may use 2, although it
// sees 64), and the split of those CPUs into compute threads and step threads that the server
// uses when the flags do not say otherwise.
#pragma once

#include <optional>
#include <string>

namespace equidiff::server {

struct CpuBudget {
  int affinity_cpus = 1;               // CPUs in the affinity mask
  std::optional<double> quota_cpus;    // the cgroup's quota / period, if a quota is set
  int usable = 1;                      // min(affinity, floor(quota)), at least 1
};

// Where the cgroup files live; tests point these at a made-up tree.
struct CgroupPaths {
  std::string proc_self_cgroup = "/proc/self/cgroup";
  std::string cgroup_root = "/sys/fs/cgroup";
};

// The cgroup CPU quota in CPUs (v2 cpu.max or v1 cpu.cfs_quota_us / cpu.cfs_period_us, the
// tightest of this cgroup and its ancestors), or nullopt when none is set or none can be read.
std::optional<double> CgroupCpuQuota(const CgroupPaths& paths = {});

// Combines the two; affinity_cpus <= 0 reads the affinity mask of this process.
CpuBudget ReadCpuBudget(int affinity_cpus = 0, const CgroupPaths& paths = {});

struct ThreadSplit {
  int compute_threads = 1;  // batches run in parallel
  int step_threads = 1;     // threads splitting each batch's step
};

// Defaults for `usable` CPUs: one batch whose steps use every CPU (so one scene alone runs on
// the whole machine), up to kMaxStepThreads per batch; beyond that more batches sharing the
// CPUs evenly, because a 320-row step split over more threads gives each too few rows to pay
// for the hand-off.
constexpr int kMaxStepThreads = 8;
ThreadSplit DefaultThreadSplit(int usable);

// "2 CPUs (affinity 2, cgroup quota none)": the start-up log line's account.
std::string Describe(const CpuBudget& budget);

}  // namespace equidiff::server
