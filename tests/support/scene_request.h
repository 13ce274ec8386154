// A test scene as the gRPC request a client would send, for the tests of the in-process server
// (server_test, calibration_server_test). Header-only: equidiff_test_support does not link the
// protobuf library, the tests that include this do.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "equidiff/engine.h"
#include "equidiff/v1/equidiff.pb.h"
#include "support/test_scenes.h"

namespace equidiff::testing {

// Agent "t" is the target, "n0".. its neighbours; samples returned.
inline v1::PredictRequest RequestFor(const Scene& s, int samples, uint64_t seed, SamplerSpec sampler) {
  v1::PredictRequest r;
  auto add = [&](const std::string& id, const std::vector<Point>& pts) {
    auto* a = r.add_agents();
    a->set_id(id);
    for (Point p : pts) {
      auto* q = a->add_history();
      q->set_x(p.x);
      q->set_y(p.y);
    }
  };
  add("t", s.target);
  for (size_t j = 0; j < s.neighbours.size(); ++j) add("n" + std::to_string(j), s.neighbours[j]);
  r.add_target_ids("t");
  r.set_samples_per_target(samples);
  r.set_seed(seed);
  r.set_sampler(sampler.kind == SamplerKind::kDdim ? v1::SAMPLER_DDIM : v1::SAMPLER_DDPM);
  r.set_ddim_steps(sampler.ddim_steps);
  r.set_return_samples(true);
  return r;
}

}  // namespace equidiff::testing
