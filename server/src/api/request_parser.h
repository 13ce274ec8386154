// PredictRequest (proto) -> validated model inputs (prepared_request.h): each target with its
// neighbours chosen from the other agents by the model's SelectNeighbourIndices. Every rejection is an
// INVALID_ARGUMENT whose message names the offending field.
#pragma once

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "equidiff/engine.h"
#include "equidiff/v1/equidiff.pb.h"
#include "scheduling/prepared_request.h"

namespace equidiff::server {

absl::StatusOr<PreparedRequest> ParseRequest(const v1::PredictRequest& request, const ModelConfig& config,
                                             const Limits& limits);

}  // namespace equidiff::server
