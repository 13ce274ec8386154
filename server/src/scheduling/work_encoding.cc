#include "scheduling/work_encoding.h"

namespace equidiff::server {

absl::Status EnsureEncoded(const Engine& engine, const TimeSource& clock, Work& w) {
  absl::MutexLock l(&w.encoding.mu);
  if (w.encoding.done) return w.encoding.status;
  const auto t0 = clock.Now();
  // Every target's scene in its own compute frame, in one GRU batch (Engine::EncodeTargets).
  std::vector<TargetRef> refs;
  for (const auto& t : w.request.targets) refs.push_back(t.ref);
  auto contexts = engine.EncodeTargets(w.request.agents, refs);
  if (contexts.ok()) {
    w.contexts = std::move(*contexts);
    for (const auto& c : w.contexts) w.noise_frames.push_back(c.noise_frame);  // in the compute frame
  } else {
    w.encoding.status = contexts.status();
  }
  w.context_ms = std::chrono::duration<double, std::milli>(clock.Now() - t0).count();
  w.encoding.done = true;
  return w.encoding.status;
}

}  // namespace equidiff::server
