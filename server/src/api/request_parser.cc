#include "api/request_parser.h"

#include <cmath>
#include <map>

#include "absl/strings/str_cat.h"
#include "equidiff/stats.h"

namespace equidiff::server {
namespace {

absl::Status Invalid(const std::string& msg) { return absl::InvalidArgumentError(msg); }

constexpr double kTimestampTolerance = 1e-3;  // seconds

// Physical plausibility. No road vehicle moves 90 m/s (324 km/h) between two 0.2 s points;
// the real NGSIM data's fastest step is 30 m/s. A track that does is a tracker glitch, and
// feeding it to the model corrupts the prediction of every target it is a neighbour of.
constexpr double kMaxSpeed = 90.0;  // m/s
// Beyond this distance from the origin (10 x the Earth's circumference) the statistics'
// squares lose every digit; world frames (UTM and the like) stay far inside it.
constexpr double kMaxCoordinate = 1e8;  // metres

// Why `track` (an agent's used points; history index of track[0] is `first_index`) cannot be
// a vehicle's, or empty if it can.
std::string ImplausibleMotion(const std::vector<Point>& track, int first_index, double dt) {
  for (size_t k = 1; k < track.size(); ++k) {
    const double step = std::hypot(track[k].x - track[k - 1].x, track[k].y - track[k - 1].y);
    if (step / dt > kMaxSpeed)
      return absl::StrCat("history moves ", step, " m between points ", first_index + k - 1, " and ",
                          first_index + k, " (", step / dt, " m/s; no vehicle exceeds ", kMaxSpeed, " m/s)");
  }
  return "";
}

}  // namespace

absl::StatusOr<PreparedRequest> ParseRequest(const v1::PredictRequest& req, const ModelConfig& cfg,
                                             const Limits& limits) {
  const int n = req.agents_size();
  if (n == 0) return Invalid("agents: the request has no agents");
  if (n > limits.max_agents) return Invalid(absl::StrCat("agents: ", n, " agents, at most ", limits.max_agents, " allowed"));
  std::map<std::string, int> index;
  bool have_end_time = false;
  double end_time = 0;
  for (int i = 0; i < n; ++i) {
    const v1::Agent& a = req.agents(i);
    const std::string f = absl::StrCat("agents[", i, "]");
    if (a.id().empty()) return Invalid(f + ".id is empty");
    auto [it, fresh] = index.emplace(a.id(), i);
    if (!fresh) return Invalid(absl::StrCat(f, ".id '", a.id(), "' duplicates agents[", it->second, "].id"));
    if (a.history_size() == 0) return Invalid(f + ".history is empty");
    for (int k = 0; k < a.history_size(); ++k)
      if (!std::isfinite(a.history(k).x()) || !std::isfinite(a.history(k).y()))
        return Invalid(absl::StrCat(f, ".history[", k, "] is not finite"));
      else if (std::abs(a.history(k).x()) > kMaxCoordinate || std::abs(a.history(k).y()) > kMaxCoordinate)
        return Invalid(absl::StrCat(f, ".history[", k, "] is more than ", kMaxCoordinate, " m from the origin"));
    if (a.timestamps_size() > 0) {
      if (a.timestamps_size() != a.history_size())
        return Invalid(absl::StrCat(f, ".timestamps has ", a.timestamps_size(), " entries but history has ", a.history_size()));
      for (int k = 0; k < a.timestamps_size(); ++k) {
        if (!std::isfinite(a.timestamps(k))) return Invalid(absl::StrCat(f, ".timestamps[", k, "] is not finite"));
        if (k > 0 && std::abs(a.timestamps(k) - a.timestamps(k - 1) - cfg.dt) > kTimestampTolerance)
          return Invalid(absl::StrCat(f, ".timestamps[", k, "] is ", a.timestamps(k) - a.timestamps(k - 1),
                                      " s after the previous one; the model needs 5 Hz (", cfg.dt, " s)"));
      }
      const double last = a.timestamps(a.timestamps_size() - 1);
      if (have_end_time && std::abs(last - end_time) > kTimestampTolerance)
        return Invalid(absl::StrCat(f, ".timestamps end at ", last, " s but other agents end at ", end_time,
                                    " s: every history must end at the same instant"));
      have_end_time = true;
      end_time = last;
    }
  }

  PreparedRequest out;
  if (req.samples_per_target() < 0 || req.samples_per_target() > limits.max_samples)
    return Invalid(absl::StrCat("samples_per_target: ", req.samples_per_target(), " is outside 0 .. ", limits.max_samples));
  out.samples = req.samples_per_target() == 0 ? 20 : req.samples_per_target();
  out.seed = req.seed();
  switch (req.sampler()) {
    case v1::SAMPLER_UNSPECIFIED:
    case v1::SAMPLER_DDPM: out.sampler.kind = SamplerKind::kDdpm; break;
    case v1::SAMPLER_DDIM: out.sampler.kind = SamplerKind::kDdim; break;
    default: return Invalid(absl::StrCat("sampler: unknown value ", static_cast<int>(req.sampler())));
  }
  out.sampler.ddim_steps = req.ddim_steps() == 0 ? 20 : req.ddim_steps();
  if (out.sampler.kind == SamplerKind::kDdim && (out.sampler.ddim_steps < 2 || out.sampler.ddim_steps > cfg.diffusion_steps))
    return Invalid(absl::StrCat("ddim_steps: ", req.ddim_steps(), " is outside 2 .. ", cfg.diffusion_steps));
  if (req.snapshot_every() < 0) return Invalid("snapshot_every: must be >= 0");
  out.snapshot_every = req.snapshot_every() == 0 ? 20 : req.snapshot_every();
  out.return_samples = req.return_samples();
  if (!req.raw_samples()) out.calibration = cfg.calibration;

  // Every agent's last (up to) 15 points, as candidate neighbours; and whether they are physically possible.
  std::vector<std::vector<Point>> tracks(n);
  std::vector<std::string> implausible(n);
  for (int i = 0; i < n; ++i) {
    const auto& h = req.agents(i).history();
    const int first = std::max(0, h.size() - cfg.history_len);
    for (int k = first; k < h.size(); ++k) tracks[i].push_back({h[k].x(), h[k].y()});
    implausible[i] = ImplausibleMotion(tracks[i], first, cfg.dt);
    if (!implausible[i].empty()) out.ignored_agents.push_back({req.agents(i).id(), implausible[i]});
  }

  std::vector<int> targets;
  if (req.target_ids_size() == 0) {
    for (int i = 0; i < n; ++i)
      if (req.agents(i).history_size() >= cfg.history_len && implausible[i].empty()) targets.push_back(i);
    if (targets.empty())
      return Invalid(absl::StrCat("target_ids: empty, and no agent has the ", cfg.history_len,
                                  "-point history a target needs",
                                  out.ignored_agents.empty() ? "" : absl::StrCat(" and plausible motion ('", out.ignored_agents[0].id,
                                                                                 "' ", out.ignored_agents[0].reason, ")")));
  } else {
    std::map<std::string, int> seen;
    for (int t = 0; t < req.target_ids_size(); ++t) {
      const std::string& id = req.target_ids(t);
      auto it = index.find(id);
      if (it == index.end()) return Invalid(absl::StrCat("target_ids[", t, "] '", id, "' is not the id of any agent"));
      if (!seen.emplace(id, t).second) return Invalid(absl::StrCat("target_ids[", t, "] '", id, "' is listed twice"));
      const int hs = req.agents(it->second).history_size();
      if (hs < cfg.history_len)
        return Invalid(absl::StrCat("agents[", it->second, "].history: target '", id, "' has ", hs,
                                    " points, a target needs ", cfg.history_len, " (2.8 s at 5 Hz)"));
      if (!implausible[it->second].empty())
        return Invalid(absl::StrCat("agents[", it->second, "]: target '", id, "' ", implausible[it->second]));
      targets.push_back(it->second);
    }
  }

  for (int ti : targets) {
    PreparedTarget t;
    t.id = req.agents(ti).id();
    t.ref.agent = ti;
    // A vehicle seen only "now" has no motion to encode: not a neighbour (docs/model.md#scene).
    std::vector<std::vector<Point>> candidates;
    std::vector<int> agent_of;
    for (int j = 0; j < n; ++j)
      if (j != ti && tracks[j].size() >= 2 && implausible[j].empty()) {
        candidates.push_back(tracks[j]);
        agent_of.push_back(j);
      }
    for (int c : SelectNeighbourIndices(tracks[ti], candidates, cfg)) t.ref.neighbours.push_back(agent_of[c]);
    t.heading = HeadingOf(tracks[ti]);
    out.targets.push_back(std::move(t));
  }
  out.agents = std::move(tracks);
  return out;
}

}  // namespace equidiff::server
