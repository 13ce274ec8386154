#include "sampler_flag.h"

#include "absl/strings/str_format.h"

namespace equidiff::client {

absl::StatusOr<v1::Sampler> ParseSampler(const std::string& name) {
  if (name == "ddpm") return v1::SAMPLER_DDPM;
  if (name == "ddim") return v1::SAMPLER_DDIM;
  return absl::InvalidArgumentError(absl::StrFormat("--sampler must be ddpm or ddim, got '%s'", name));
}

}  // namespace equidiff::client
