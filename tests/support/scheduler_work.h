// Work for the scheduler tests (scheduler_test, admission_test) without the API layer: a scene
// as a prepared one-target request, and a future for the request's final status. Header-only,
// so that equidiff_test_support itself does not depend on the scheduler.
#pragma once

#include <future>
#include <memory>
#include <random>

#include "absl/status/status.h"
#include "scheduling/work.h"
#include "support/test_scenes.h"

namespace equidiff::testing {

// `s` as a one-target request of `samples` rows: agent 0 the target, the rest its neighbours.
inline std::shared_ptr<server::Work> WorkFor(const Scene& s, int samples, SamplerSpec sampler) {
  auto w = std::make_shared<server::Work>();
  w->request.agents.push_back(s.target);
  server::PreparedTarget t{"t", {0, {}}, {}};
  for (size_t j = 0; j < s.neighbours.size(); ++j) {
    w->request.agents.push_back(s.neighbours[j]);
    t.ref.neighbours.push_back(static_cast<int>(j) + 1);
  }
  w->request.targets.push_back(t);
  w->request.samples = samples;
  w->request.seed = 7;
  w->request.sampler = sampler;
  return w;
}

// The same on a random scene with two neighbours.
inline std::shared_ptr<server::Work> WorkFor(std::mt19937& gen, int samples, SamplerSpec sampler) {
  return WorkFor(RandomScene(gen, 2), samples, sampler);
}

// Resolves with the request's final status (it takes the Work's on_done).
inline std::future<absl::Status> Watch(server::Work& w) {
  auto done = std::make_shared<std::promise<absl::Status>>();
  w.on_done = [done](const absl::Status& s, server::Work&) { done->set_value(s); };
  return done->get_future();
}

}  // namespace equidiff::testing
