#include "equidiff/diffusion_batch.h"

#include <algorithm>

#include "equidiff/noise.h"

namespace equidiff {

DiffusionBatch::DiffusionBatch(const ModelParams& p, int max_rows, int threads, const Bf16DenoiserWeights* bf16)
    : p_(p), pool_(std::max(1, threads)), slots_(max_rows) {
  const int t = std::max(1, threads);
  denoisers_.reserve(t);
  for (int i = 0; i < t; ++i) denoisers_.emplace_back(p, max_rows, bf16);  // a part can hold every row
  const int dims = 2 * p.config.future_len;
  x_.resize(dims, max_rows);
  eps_.resize(dims, max_rows);
  z_.resize(dims, max_rows);
  free_.reserve(max_rows);
  active_.reserve(max_rows);
  finished_.reserve(max_rows);
  rows_.resize(max_rows);
  row_slots_.resize(max_rows);
  for (int i = max_rows - 1; i >= 0; --i) free_.push_back(i);
}

void DiffusionBatch::DrawNoise(const Slot& s, int iteration, float* out) {
  const int dims = 2 * p_.config.future_len;
  IterationNormals(s.spec.seed, s.spec.sample_index, iteration, out, dims);
  if (s.spec.noise_rotation) {
    const Eigen::Matrix2f& r = *s.spec.noise_rotation;
    for (int t = 0; t < dims; t += 2) {
      const float zx = out[t], zy = out[t + 1];
      out[t] = zx * r(0, 0) + zy * r(1, 0);
      out[t + 1] = zx * r(0, 1) + zy * r(1, 1);
    }
  }
}

int DiffusionBatch::Add(const RowSpec& spec) {
  if (free_.empty()) return -1;
  const int slot = free_.back();
  free_.pop_back();
  Slot& s = slots_[slot];
  s.spec = spec;
  s.iteration = 0;
  s.used = true;
  DrawNoise(s, 0, x_.col(slot).data());
  active_.push_back(slot);
  return slot;
}

void DiffusionBatch::Remove(int slot) {
  if (!slots_[slot].used) return;
  slots_[slot].used = false;
  active_.erase(std::find(active_.begin(), active_.end(), slot));
  auto f = std::find(finished_.begin(), finished_.end(), slot);
  if (f != finished_.end()) finished_.erase(f);
  free_.push_back(slot);
}

void DiffusionBatch::Step() {
  int n = 0;
  for (int slot : active_) {
    const Slot& s = slots_[slot];
    if (s.iteration >= s.spec.schedule->iterations()) continue;  // finished, awaiting removal
    rows_[n] = {s.spec.ctx, s.spec.schedule->timesteps[s.iteration], x_.col(slot).data(), eps_.col(slot).data()};
    row_slots_[n++] = slot;
  }
  if (n == 0) return;
  step_rows_ = n;
  // Enough rows per thread to pay for the hand-off; otherwise one thread does it all.
  step_parts_ = std::min<int>(denoisers_.size(), std::max(1, n / 8));
  pool_.Run(step_parts_, &DiffusionBatch::RunPart, this);
  for (int i = 0; i < n; ++i) {
    const int slot = row_slots_[i];
    if (slots_[slot].iteration == slots_[slot].spec.schedule->iterations()) finished_.push_back(slot);
  }
}

// x <- a x + b eps (+ sigma z, the next iteration's noise) for one row that was just denoised.
void DiffusionBatch::Advance(int slot) {
  Slot& s = slots_[slot];
  const Schedule& sch = *s.spec.schedule;
  const int it = s.iteration;
  auto x = x_.col(slot);
  x = sch.a[it] * x + sch.b[it] * eps_.col(slot);
  if (sch.sigma[it] > 0) {
    DrawNoise(s, it + 1, z_.col(slot).data());
    x += sch.sigma[it] * z_.col(slot);
  }
  ++s.iteration;
}

// A part denoises its rows and advances them: the update and its noise draws (5-7 % of a step's
// time on one thread) run on the part's own thread instead of after every part has finished.
void DiffusionBatch::RunPart(void* self, int part) {
  auto* b = static_cast<DiffusionBatch*>(self);
  const int parts = b->step_parts_;
  const int begin = b->step_rows_ * part / parts, end = b->step_rows_ * (part + 1) / parts;
  b->denoisers_[part].Run(b->rows_.data() + begin, end - begin);
  for (int i = begin; i < end; ++i) b->Advance(b->row_slots_[i]);
}

void DiffusionBatch::Positions(int slot, double* out) const {
  std::vector<Point> traj;
  Trajectory(slot, traj);
  for (size_t t = 0; t < traj.size(); ++t) {
    out[2 * t] = traj[t].x;
    out[2 * t + 1] = traj[t].y;
  }
}

void DiffusionBatch::Trajectory(int slot, std::vector<Point>& out) const {
  const ModelConfig& cfg = p_.config;
  const SceneContext& ctx = *slots_[slot].spec.ctx;
  const bool residual = cfg.parameterisation == Parameterisation::kCvResidual;
  out.resize(cfg.future_len);
  // Accumulate in float like the twin's cumsum, then place in the world frame in double
  // (from the compute frame, scene_frame.h).
  float sx = 0, sy = 0;
  const float scale = static_cast<float>(cfg.future_scale);
  for (int t = 0; t < cfg.future_len; ++t) {
    float ox = x_(2 * t, slot) * scale, oy = x_(2 * t + 1, slot) * scale;
    if (residual) {
      ox += ctx.last_offset[0];
      oy += ctx.last_offset[1];
    }
    sx += ox;
    sy += oy;
    out[t] = ctx.frame.ToWorld({ctx.now.x + sx, ctx.now.y + sy});
  }
}

void DiffusionBatch::HarvestFinished(const std::function<void(const RowSpec&, std::vector<Point>&&)>& take) {
  const std::vector<int> done = finished_;  // Remove() edits finished_
  for (int slot : done) {
    std::vector<Point> traj;
    Trajectory(slot, traj);
    take(slots_[slot].spec, std::move(traj));
    Remove(slot);
  }
}

}  // namespace equidiff
