// The server's limits (GetModelInfo) checked on a request before it is sent: a request that
// would be refused for its size fails at once, with the status the server would answer and a
// message naming the limit. The server checks again; this only saves the round trip.
#pragma once

#include "absl/status/status.h"
#include "equidiff/v1/equidiff.pb.h"

namespace equidiff::client {

// OK, or INVALID_ARGUMENT (agents, samples) / RESOURCE_EXHAUSTED (rows, stream rows, bytes)
// naming the limit of `info` that `request` breaks. A limit the server did not report (0) is
// not checked.
absl::Status CheckAgainstLimits(const v1::PredictRequest& request, const v1::ModelInfo& info, bool stream);

}  // namespace equidiff::client
