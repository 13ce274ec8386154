#include "ops/cpu_budget.h"

#include <sched.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>
#include <vector>

#include "absl/strings/ascii.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"

namespace equidiff::server {
namespace {

std::optional<std::string> ReadFile(const std::string& path) {
  std::ifstream in(path);
  if (!in) return std::nullopt;
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// "/a/b/c" -> "/a/b/c", "/a/b", "/a", "": the cgroup and each ancestor, since a quota set on
// an ancestor limits every cgroup below it.
std::vector<std::string> SelfAndAncestors(std::string path) {
  std::vector<std::string> out;
  while (!path.empty() && path.back() == '/') path.pop_back();
  while (true) {
    out.push_back(path);
    const size_t slash = path.rfind('/');
    if (slash == std::string::npos || path.empty()) break;
    path.resize(slash);
  }
  return out;
}

// cgroup v2: "max 100000" (no quota) or "200000 100000" (quota, period in microseconds).
std::optional<double> ParseCpuMax(const std::string& text) {
  std::vector<std::string> f = absl::StrSplit(text, absl::ByAnyChar(" \n"), absl::SkipEmpty());
  double quota = 0, period = 0;
  if (f.size() < 2 || f[0] == "max" || !absl::SimpleAtod(f[0], &quota) || !absl::SimpleAtod(f[1], &period) ||
      quota <= 0 || period <= 0)
    return std::nullopt;
  return quota / period;
}

// cgroup v1: cpu.cfs_quota_us is -1 without a quota.
std::optional<double> ParseCfs(const std::string& quota_text, const std::string& period_text) {
  double quota = 0, period = 0;
  if (!absl::SimpleAtod(absl::StripAsciiWhitespace(quota_text), &quota) ||
      !absl::SimpleAtod(absl::StripAsciiWhitespace(period_text), &period) || quota <= 0 || period <= 0)
    return std::nullopt;
  return quota / period;
}

void KeepTightest(std::optional<double>& best, std::optional<double> q) {
  if (q && (!best || *q < *best)) best = q;
}

// The quota of one cgroup directory (v2 or v1 files), if it has one.
std::optional<double> QuotaIn(const std::string& dir) {
  if (auto v2 = ReadFile(dir + "/cpu.max")) return ParseCpuMax(*v2);
  auto quota = ReadFile(dir + "/cpu.cfs_quota_us"), period = ReadFile(dir + "/cpu.cfs_period_us");
  if (quota && period) return ParseCfs(*quota, *period);
  return std::nullopt;
}

}  // namespace

std::optional<double> CgroupCpuQuota(const CgroupPaths& paths) {
  const auto self = ReadFile(paths.proc_self_cgroup);
  if (!self) return std::nullopt;
  std::optional<double> best;
  for (absl::string_view line : absl::StrSplit(*self, '\n', absl::SkipEmpty())) {
    // "hierarchy-id:controllers:path"; v2 is "0::path", v1's CPU line names "cpu".
    std::vector<std::string> f = absl::StrSplit(line, absl::MaxSplits(':', 2));
    if (f.size() != 3) continue;
    std::vector<std::string> dirs;
    if (f[1].empty()) {
      dirs.push_back(paths.cgroup_root);
    } else {
      std::vector<absl::string_view> controllers = absl::StrSplit(f[1], ',');
      if (std::find(controllers.begin(), controllers.end(), "cpu") == controllers.end()) continue;
      dirs = {paths.cgroup_root + "/" + f[1], paths.cgroup_root + "/cpu"};
    }
    for (const std::string& root : dirs) {
      for (const std::string& rel : SelfAndAncestors(f[2])) KeepTightest(best, QuotaIn(root + rel));
    }
  }
  return best;
}

CpuBudget ReadCpuBudget(int affinity_cpus, const CgroupPaths& paths) {
  CpuBudget b;
  if (affinity_cpus <= 0) {
    cpu_set_t set;
    CPU_ZERO(&set);
    affinity_cpus = sched_getaffinity(0, sizeof(set), &set) == 0 ? CPU_COUNT(&set) : 1;
  }
  b.affinity_cpus = std::max(1, affinity_cpus);
  b.quota_cpus = CgroupCpuQuota(paths);
  b.usable = b.affinity_cpus;
  // Rounded down: a thread more than the quota pays for is throttled mid-step, and every
  // step of the batch waits for its slowest thread.
  if (b.quota_cpus) b.usable = std::min(b.usable, std::max(1, static_cast<int>(std::floor(*b.quota_cpus))));
  return b;
}

ThreadSplit DefaultThreadSplit(int usable) {
  usable = std::max(1, usable);
  ThreadSplit s;
  // As few batches as keep each at most kMaxStepThreads wide, the CPUs shared evenly.
  s.compute_threads = (usable + kMaxStepThreads - 1) / kMaxStepThreads;
  s.step_threads = usable / s.compute_threads;
  return s;
}

std::string Describe(const CpuBudget& b) {
  return absl::StrFormat("%d CPUs (affinity %d, cgroup quota %s)", b.usable, b.affinity_cpus,
                         b.quota_cpus ? absl::StrFormat("%.2f", *b.quota_cpus) : std::string("none"));
}

}  // namespace equidiff::server
