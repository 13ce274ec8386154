// --sampler as the API's enum: only the names the server implements, anything else is an
// error (a typo must not silently run the 200-step DDPM sampler).
#pragma once

#include <string>

#include "absl/status/statusor.h"
#include "equidiff/v1/equidiff.pb.h"

namespace equidiff::client {

// "ddpm" or "ddim" (lower case, as documented for the flag).
absl::StatusOr<v1::Sampler> ParseSampler(const std::string& name);

}  // namespace equidiff::client
