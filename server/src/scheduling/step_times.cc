#include "scheduling/step_times.h"

#include <algorithm>
#include <cmath>

namespace equidiff::server {
namespace {

double MedianOf(std::array<double, StepTimes::kWindow> steps, int count) {
  auto mid = steps.begin() + count / 2;
  std::nth_element(steps.begin(), mid, steps.begin() + count);
  if (count % 2 == 1) return *mid;
  return (*mid + *std::max_element(steps.begin(), mid)) / 2;
}

}  // namespace

// Bucket b holds batches of 2^(b-1) + 1 to 2^b rows (bucket 0: one row).
int StepTimes::BucketOf(int rows) {
  int b = 0;
  while (b < kBuckets - 1 && (1 << b) < rows) ++b;
  return b;
}

void StepTimes::Observe(int rows, double seconds) {
  if (rows <= 0 || !(seconds > 0) || !std::isfinite(seconds)) return;
  absl::MutexLock l(&mu_);
  Bucket& b = buckets_[BucketOf(rows)];
  b.steps[b.next] = seconds;
  b.rows[b.next] = rows;
  b.next = (b.next + 1) % kWindow;
  b.count = std::min(b.count + 1, kWindow);
  b.last = clock_.Now();
  if (b.count < kMinSteps) return;
  b.median = MedianOf(b.steps, b.count);
  b.mean_rows = 0;
  for (int i = 0; i < b.count; ++i) b.mean_rows += b.rows[i];
  b.mean_rows /= b.count;
  b.floor = b.floor > 0 ? std::min(b.floor, b.median) : b.median;
}

bool StepTimes::known() const {
  absl::MutexLock l(&mu_);
  return std::any_of(buckets_.begin(), buckets_.end(), [](const Bucket& b) { return b.count >= kMinSteps; });
}

double StepTimes::StepSeconds(int rows) const {
  absl::MutexLock l(&mu_);
  return Estimate(rows, /*unloaded=*/false);
}

double StepTimes::UnloadedStepSeconds(int rows) const {
  absl::MutexLock l(&mu_);
  return Estimate(rows, /*unloaded=*/true);
}

double StepTimes::BucketSeconds(const Bucket& b, bool unloaded, Clock::time_point now) const {
  return unloaded || now - b.last > kStaleAfter ? b.floor : b.median;
}

double StepTimes::Estimate(int rows, bool unloaded) const {
  rows = std::max(1, rows);
  const int want = BucketOf(rows);
  const auto now = clock_.Now();
  auto usable = [&](int b) { return buckets_[b].count >= kMinSteps; };
  if (usable(want)) return BucketSeconds(buckets_[want], unloaded, now);
  int above = -1, below = -1, below2 = -1;
  for (int b = want + 1; b < kBuckets && above < 0; ++b)
    if (usable(b)) above = b;
  for (int b = want - 1; b >= 0 && below2 < 0; --b)
    if (usable(b)) (below < 0 ? below : below2) = b;
  auto point = [&](int b) { return std::pair(buckets_[b].mean_rows, BucketSeconds(buckets_[b], unloaded, now)); };
  // The line through two buckets' (rows, seconds), at `rows`, never below the larger one's
  // seconds beyond it nor decreasing with rows.
  auto along = [&](int lo, int hi) {
    const auto [r0, t0] = point(lo);
    const auto [r1, t1] = point(hi);
    const double slope = r1 > r0 ? std::max(0.0, (t1 - t0) / (r1 - r0)) : 0.0;
    return std::max(t0, t0 + slope * (rows - r0));
  };
  if (below >= 0 && above >= 0) return std::min(along(below, above), point(above).second);
  if (above >= 0) return point(above).second;
  if (below < 0) return 0;
  if (below2 >= 0) return along(below2, below);
  const auto [r0, t0] = point(below);
  return t0 * rows / r0;
}

}  // namespace equidiff::server
