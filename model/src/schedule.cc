#include "equidiff/schedule.h"

#include <cmath>

#include "absl/strings/str_cat.h"

namespace equidiff {

std::vector<double> Betas(const ModelConfig& cfg) {
  const int k = cfg.diffusion_steps;
  std::vector<double> b(k);
  // numpy.linspace: start + i * step, with the last value exactly the end.
  const double step = k > 1 ? (cfg.beta_end - cfg.beta_start) / (k - 1) : 0.0;
  for (int i = 0; i < k; ++i) b[i] = cfg.beta_start + i * step;
  if (k > 1) b[k - 1] = cfg.beta_end;
  return b;
}

std::vector<double> AlphaBars(const ModelConfig& cfg) {
  std::vector<double> b = Betas(cfg), out(b.size());
  double prod = 1.0;
  for (size_t i = 0; i < b.size(); ++i) out[i] = prod *= 1.0 - b[i];
  return out;
}

Schedule DdpmSchedule(const ModelConfig& cfg) {
  const std::vector<double> beta = Betas(cfg), abar = AlphaBars(cfg);
  Schedule s;
  s.kind = SamplerKind::kDdpm;
  for (int k = cfg.diffusion_steps - 1; k >= 0; --k) {
    const double alpha = 1.0 - beta[k];
    s.timesteps.push_back(k);
    s.a.push_back(static_cast<float>(1.0 / std::sqrt(alpha)));
    s.b.push_back(static_cast<float>(-beta[k] / (std::sqrt(1.0 - abar[k]) * std::sqrt(alpha))));
    s.sigma.push_back(k == 0 ? 0.0f : static_cast<float>(std::sqrt(beta[k])));
  }
  return s;
}

absl::StatusOr<Schedule> DdimSchedule(const ModelConfig& cfg, int steps) {
  if (steps < 2 || steps > cfg.diffusion_steps)
    return absl::InvalidArgumentError(
        absl::StrCat("DDIM steps must be in [2, ", cfg.diffusion_steps, "], got ", steps));
  const std::vector<double> abar = AlphaBars(cfg);
  const int kmax = cfg.diffusion_steps - 1;
  Schedule s;
  s.kind = SamplerKind::kDdim;
  for (int i = steps - 1; i >= 0; --i) s.timesteps.push_back((kmax * i + (steps - 1) / 2) / (steps - 1));
  for (int i = 0; i < steps; ++i) {
    const double cur = abar[s.timesteps[i]];
    const double prev = i + 1 < steps ? abar[s.timesteps[i + 1]] : 1.0;
    s.a.push_back(static_cast<float>(std::sqrt(prev) / std::sqrt(cur)));
    s.b.push_back(static_cast<float>(std::sqrt(1.0 - prev) - std::sqrt(prev) * std::sqrt(1.0 - cur) / std::sqrt(cur)));
    s.sigma.push_back(0.0f);
  }
  return s;
}

}  // namespace equidiff
