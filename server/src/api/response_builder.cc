#include "api/response_builder.h"

#include <cmath>

#include "absl/strings/str_cat.h"
#include "equidiff/calibration.h"
#include "equidiff/stats.h"

namespace equidiff::server {
namespace {

void SetTrajectory(const std::vector<Point>& pts, v1::Trajectory* t) {
  for (const Point& p : pts) {
    auto* q = t->add_points();
    q->set_x(p.x);
    q->set_y(p.y);
  }
}

absl::Status NotFinite(const std::string& target, int step, const char* what) {
  return absl::InternalError(absl::StrCat("the prediction for target '", target, "' is not finite (", what, " at step ",
                                          step + 1, "); nothing is returned"));
}

absl::Status CheckFinite(const std::string& target, const std::vector<std::vector<Point>>& samples,
                         const std::vector<StepStats>& stats) {
  for (const auto& sample : samples)
    for (size_t t = 0; t < sample.size(); ++t)
      if (!std::isfinite(sample[t].x) || !std::isfinite(sample[t].y))
        return NotFinite(target, static_cast<int>(t), "a sample");
  for (size_t t = 0; t < stats.size(); ++t) {
    const StepStats& s = stats[t];
    for (double v : {s.mean.x, s.mean.y, s.cov_xx, s.cov_xy, s.cov_yy, s.semi_major, s.semi_minor, s.angle,
                     s.along_std, s.cross_std, s.p50, s.p90, s.p99})
      if (!std::isfinite(v)) return NotFinite(target, static_cast<int>(t), "a statistic");
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status BuildResponse(const Work& w, double dt, const std::string& model_version, v1::PredictResponse* out) {
  for (const IgnoredAgent& a : w.request.ignored_agents) {
    auto* ia = out->add_ignored_agents();
    ia->set_id(a.id);
    ia->set_reason(a.reason);
  }
  for (size_t i = 0; i < w.request.targets.size(); ++i) {
    const PreparedTarget& target = w.request.targets[i];
    auto* tp = out->add_targets();
    tp->set_id(target.id);
    tp->set_num_neighbours(static_cast<int>(target.ref.neighbours.size()));
    // The statistics are those of the returned samples: calibrated first (a copy; the identity,
    // as for raw_samples, leaves them as drawn).
    std::vector<std::vector<Point>> samples = w.samples[i];
    if (!w.request.calibration.IsIdentity()) {
      if (target.ref.agent < 0 || target.ref.agent >= static_cast<int>(w.request.agents.size()))
        return absl::InternalError(absl::StrCat("target '", target.id, "' has no agent track to calibrate along"));
      ApplyCalibration(w.request.calibration, w.request.agents[target.ref.agent], dt, &samples);
    }
    const std::vector<StepStats> stats = ComputeStepStats(samples, target.heading, dt);
    if (auto s = CheckFinite(target.id, samples, stats); !s.ok()) return s;
    for (const StepStats& s : stats) {
      auto* st = tp->add_steps();
      st->set_t(s.t);
      st->mutable_mean()->set_x(s.mean.x);
      st->mutable_mean()->set_y(s.mean.y);
      st->set_cov_xx(s.cov_xx);
      st->set_cov_xy(s.cov_xy);
      st->set_cov_yy(s.cov_yy);
      st->mutable_ellipse95()->set_semi_major(s.semi_major);
      st->mutable_ellipse95()->set_semi_minor(s.semi_minor);
      st->mutable_ellipse95()->set_angle(s.angle);
      st->set_along_track_std(s.along_std);
      st->set_cross_track_std(s.cross_std);
      st->set_distance_p50(s.p50);
      st->set_distance_p90(s.p90);
      st->set_distance_p99(s.p99);
    }
    if (w.request.return_samples)
      for (const auto& smp : samples) SetTrajectory(smp, tp->add_samples());
  }
  auto* t = out->mutable_timings();
  t->set_queue_ms(w.queue_ms);
  t->set_context_ms(w.context_ms);
  t->set_diffusion_ms(w.diffusion_ms);
  t->set_total_ms(w.total_ms);
  out->set_model_version(model_version);
  return absl::OkStatus();
}

void BuildSnapshot(const Work& w, int iteration, int next_k, const Work::States& states, v1::Snapshot* out) {
  out->set_iteration(iteration);
  out->set_diffusion_step(next_k);
  for (size_t i = 0; i < states.size(); ++i) {
    auto* ts = out->add_targets();
    ts->set_id(w.request.targets[i].id);
    for (const auto& smp : states[i]) SetTrajectory(smp, ts->add_samples());
  }
}

}  // namespace equidiff::server
