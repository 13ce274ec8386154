// Model results -> proto replies (statistics per step, optional raw samples, timings).
#pragma once

#include "equidiff/v1/equidiff.pb.h"
#include "work.h"

namespace equidiff::server {

void BuildResponse(const Work& work, double dt, const std::string& model_version, v1::PredictResponse* out);
void BuildSnapshot(const Work& work, int iteration, int next_k, const Work::States& states, v1::Snapshot* out);

}  // namespace equidiff::server
