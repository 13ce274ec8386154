// Model results -> proto replies (statistics per step, optional raw samples, timings).
#pragma once

#include "absl/status/status.h"
#include "equidiff/v1/equidiff.pb.h"
#include "scheduling/work.h"

namespace equidiff::server {

// INTERNAL, naming the target, step and statistic, when any sample or statistic is not
// finite: a reply with NaN or Inf is never sent with OK.
absl::Status BuildResponse(const Work& work, double dt, const std::string& model_version, v1::PredictResponse* out);
void BuildSnapshot(const Work& work, int iteration, int next_k, const Work::States& states, v1::Snapshot* out);

}  // namespace equidiff::server
