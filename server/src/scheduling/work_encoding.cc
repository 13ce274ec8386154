#include "scheduling/work_encoding.h"

namespace equidiff::server {

absl::Status EnsureEncoded(const Engine& engine, const TimeSource& clock, Work& w) {
  absl::MutexLock l(&w.encoding.mu);
  if (w.encoding.done) return w.encoding.status;
  const auto t0 = clock.Now();
  // Each agent's GRU runs once for the whole request, shared by every target it is near.
  std::vector<TargetRef> refs;
  for (const auto& t : w.request.targets) refs.push_back(t.ref);
  auto contexts = engine.EncodeTargets(w.request.agents, refs);
  if (contexts.ok()) {
    w.contexts = std::move(*contexts);
    for (const auto& t : w.request.targets) w.noise_frames.push_back(TargetNoiseFrame(w.request.agents[t.ref.agent]));
  } else {
    w.encoding.status = contexts.status();
  }
  w.context_ms = std::chrono::duration<double, std::milli>(clock.Now() - t0).count();
  w.encoding.done = true;
  return w.encoding.status;
}

}  // namespace equidiff::server
