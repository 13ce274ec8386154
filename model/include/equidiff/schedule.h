// Diffusion schedules (docs/model.md#diffusion). Every sampler iteration i is x <- a_i x + b_i eps_hat +
// sigma_i z with the denoiser called at step timesteps[i], so DDPM and DDIM run through the
// same loop. Coefficients are computed in double and applied in float, as in the twin.
#pragma once

#include <vector>

#include "absl/status/statusor.h"
#include "equidiff/config.h"

namespace equidiff {

enum class SamplerKind { kDdpm, kDdim };

struct Schedule {
  SamplerKind kind = SamplerKind::kDdpm;
  std::vector<int> timesteps;  // descending
  std::vector<float> a, b, sigma;
  int iterations() const { return static_cast<int>(timesteps.size()); }
};

std::vector<double> Betas(const ModelConfig& cfg);
std::vector<double> AlphaBars(const ModelConfig& cfg);

// The paper's ancestral sampler: K iterations, sigma_k = sqrt(beta_k), z = 0 on the last.
Schedule DdpmSchedule(const ModelConfig& cfg);
// DDIM, eta = 0, `steps` timesteps evenly spread over [0, K-1] with both ends included.
absl::StatusOr<Schedule> DdimSchedule(const ModelConfig& cfg, int steps);

}  // namespace equidiff
