#include "equidiff/config.h"

#include <set>

#include "absl/strings/str_cat.h"
#include "nlohmann/json.hpp"

namespace equidiff {
namespace {

using nlohmann::json;

template <typename T>
absl::Status Read(const json& j, const char* key, T* out, std::set<std::string>* seen) {
  seen->insert(key);
  auto it = j.find(key);
  if (it == j.end()) return absl::InvalidArgumentError(absl::StrCat("config: missing key '", key, "'"));
  if constexpr (std::is_same_v<T, int>) {
    if (!it->is_number_integer())
      return absl::InvalidArgumentError(absl::StrCat("config: '", key, "' must be an integer"));
  } else if constexpr (std::is_same_v<T, double>) {
    if (!it->is_number())
      return absl::InvalidArgumentError(absl::StrCat("config: '", key, "' must be a number"));
  } else {
    if (!it->is_string())
      return absl::InvalidArgumentError(absl::StrCat("config: '", key, "' must be a string"));
  }
  *out = it->get<T>();
  return absl::OkStatus();
}

// A key added after weights files were first shipped: absent means the default.
template <typename T>
absl::Status ReadOptional(const json& j, const char* key, T* out, std::set<std::string>* seen) {
  if (!j.contains(key)) {
    seen->insert(key);
    return absl::OkStatus();
  }
  return Read(j, key, out, seen);
}

absl::Status Positive(const char* key, double v) {
  if (v > 0) return absl::OkStatus();
  return absl::InvalidArgumentError(absl::StrCat("config: '", key, "' must be > 0, got ", v));
}

}  // namespace

std::string VariantName(Variant v) {
  switch (v) {
    case Variant::kEquiDiff: return "equidiff";
    case Variant::kNoGat: return "equidiff-ctx";
    case Variant::kFlat: return "equidiff-eq";
  }
  return "?";
}

absl::StatusOr<ModelConfig> ParseModelConfig(const std::string& json_text) {
  json j = json::parse(json_text, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded() || !j.is_object())
    return absl::InvalidArgumentError("config: metadata 'config' is not a JSON object");
  ModelConfig c;
  std::set<std::string> seen;
  std::string variant, param;
#define EQD_READ(key, field) \
  if (auto s = Read(j, key, &c.field, &seen); !s.ok()) return s;
  if (auto s = Read(j, "variant", &variant, &seen); !s.ok()) return s;
  if (auto s = Read(j, "parameterisation", &param, &seen); !s.ok()) return s;
  EQD_READ("hidden_dim", hidden_dim) EQD_READ("channels", channels) EQD_READ("blocks", blocks)
  EQD_READ("heads", heads) EQD_READ("gat_heads", gat_heads) EQD_READ("history_len", history_len)
  EQD_READ("future_len", future_len) EQD_READ("max_neighbours", max_neighbours)
  EQD_READ("neighbour_radius", neighbour_radius) EQD_READ("dt", dt)
  EQD_READ("diffusion_steps", diffusion_steps) EQD_READ("beta_start", beta_start)
  EQD_READ("beta_end", beta_end) EQD_READ("length_scale", length_scale)
  EQD_READ("offset_scale", offset_scale) EQD_READ("future_scale", future_scale)
  EQD_READ("speed_scale", speed_scale) EQD_READ("norm_eps", norm_eps)
  EQD_READ("layernorm_eps", layernorm_eps) EQD_READ("vnrelu_eps", vnrelu_eps)
  EQD_READ("min_speed", min_speed) EQD_READ("step_embed_dim", step_embed_dim)
  if (auto s = ReadOptional(j, "gat_edges", &c.gat_edges, &seen); !s.ok()) return s;
  if (auto s = ReadOptional(j, "gat_heading_eps", &c.gat_heading_eps, &seen); !s.ok()) return s;
#undef EQD_READ
  for (auto it = j.begin(); it != j.end(); ++it)
    if (!seen.count(it.key()))
      return absl::InvalidArgumentError(absl::StrCat("config: unknown key '", it.key(), "'"));

  if (variant == "equidiff") c.variant = Variant::kEquiDiff;
  else if (variant == "equidiff-ctx") c.variant = Variant::kNoGat;
  else if (variant == "equidiff-eq") c.variant = Variant::kFlat;
  else return absl::InvalidArgumentError(absl::StrCat("config: unknown variant '", variant, "'"));
  if (param == "offsets") c.parameterisation = Parameterisation::kOffsets;
  else if (param == "cv_residual") c.parameterisation = Parameterisation::kCvResidual;
  else return absl::InvalidArgumentError(absl::StrCat("config: unknown parameterisation '", param, "'"));

  for (auto [key, v] : {std::pair<const char*, double>{"hidden_dim", c.hidden_dim},
                        {"channels", c.channels}, {"blocks", c.blocks}, {"heads", c.heads},
                        {"gat_heads", c.gat_heads}, {"future_len", c.future_len},
                        {"max_neighbours", c.max_neighbours}, {"dt", c.dt},
                        {"diffusion_steps", c.diffusion_steps}, {"length_scale", c.length_scale},
                        {"offset_scale", c.offset_scale}, {"future_scale", c.future_scale},
                        {"speed_scale", c.speed_scale}, {"norm_eps", c.norm_eps},
                        {"step_embed_dim", c.step_embed_dim}, {"neighbour_radius", c.neighbour_radius}})
    if (auto s = Positive(key, v); !s.ok()) return s;
  if (c.gat_edges != 0 && c.gat_edges != kGatEdgeFeatures)
    return absl::InvalidArgumentError(absl::StrCat("config: 'gat_edges' must be 0 or ", kGatEdgeFeatures, ", got ", c.gat_edges));
  if (c.gat_edges && c.variant == Variant::kNoGat)
    return absl::InvalidArgumentError("config: 'gat_edges' needs the GAT, which variant 'equidiff-ctx' does not have");
  if (auto s = Positive("gat_heading_eps", c.gat_heading_eps); !s.ok()) return s;
  if (c.gat_edges && c.history_len < 6)
    return absl::InvalidArgumentError("config: 'gat_edges' needs 'history_len' >= 6 (the heading is the last 1 s)");
  if (c.history_len < 2) return absl::InvalidArgumentError("config: 'history_len' must be >= 2");
  if (c.channels % c.heads)
    return absl::InvalidArgumentError("config: 'channels' must be divisible by 'heads'");
  if (c.step_embed_dim % 2) return absl::InvalidArgumentError("config: 'step_embed_dim' must be even");
  if (!(c.beta_start > 0 && c.beta_start <= c.beta_end && c.beta_end < 1))
    return absl::InvalidArgumentError("config: betas must satisfy 0 < beta_start <= beta_end < 1");
  return c;
}

}  // namespace equidiff
