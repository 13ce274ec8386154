#include "equidiff/encoder.h"

#include <cmath>

namespace equidiff {
namespace {

// Offsets and GRU inputs of one track, centred on the target's position now. Slots are
// aligned at the end: a track of L points fills the last L-1 of T slots.
struct Motion {
  Matrix offsets;  // T x 2 (metres), zero before the first valid slot
  Matrix inputs;   // 2 x T: [speed / speed_scale, signed turning angle]
  int first = 0;   // first valid slot
};

Motion ComputeMotion(const std::vector<Point>& track, Point origin, const ModelConfig& cfg) {
  const int t = cfg.history_offsets();
  Motion m;
  m.offsets = Matrix::Zero(t, 2);
  m.inputs = Matrix::Zero(2, t);
  m.first = t - (static_cast<int>(track.size()) - 1);
  std::vector<float> speed(t, 0.0f);
  for (size_t i = 1; i < track.size(); ++i) {
    const int slot = m.first + static_cast<int>(i) - 1;
    // Centre in double, then round: the same float values the PyTorch twin sees after its
    // own centring for coordinates of ordinary size, and exact for huge ones.
    const float x1 = static_cast<float>(track[i].x - origin.x), y1 = static_cast<float>(track[i].y - origin.y);
    const float x0 = static_cast<float>(track[i - 1].x - origin.x), y0 = static_cast<float>(track[i - 1].y - origin.y);
    m.offsets(slot, 0) = x1 - x0;
    m.offsets(slot, 1) = y1 - y0;
    speed[slot] = std::sqrt(m.offsets(slot, 0) * m.offsets(slot, 0) + m.offsets(slot, 1) * m.offsets(slot, 1)) /
                  static_cast<float>(cfg.dt);
  }
  const float min_speed = static_cast<float>(cfg.min_speed);
  for (int s = m.first; s < t; ++s) {
    m.inputs(0, s) = speed[s] / static_cast<float>(cfg.speed_scale);
    if (s > m.first && speed[s] >= min_speed && speed[s - 1] >= min_speed) {
      const float px = m.offsets(s - 1, 0), py = m.offsets(s - 1, 1);
      const float vx = m.offsets(s, 0), vy = m.offsets(s, 1);
      m.inputs(1, s) = std::atan2(px * vy - py * vx, px * vx + py * vy);
    }
  }
  return m;
}

float Sigmoid(float x) { return 1.0f / (1.0f + std::exp(-x)); }

// GRU over all vehicles at once (one column each); a column is updated only from its first
// valid slot on, so shorter histories start from h = 0 exactly as in the twin.
Matrix RunGru(const GruParams& g, const std::vector<Motion>& motions, int d, int t) {
  const int v = static_cast<int>(motions.size());
  Matrix h = Matrix::Zero(d, v), x(2, v), gi(3 * d, v), gh(3 * d, v);
  for (int s = 0; s < t; ++s) {
    for (int j = 0; j < v; ++j) x.col(j) = motions[j].inputs.col(s);
    gi.noalias() = g.w_ih * x;
    gi.colwise() += g.b_ih;
    gh.noalias() = g.w_hh * h;
    gh.colwise() += g.b_hh;
    for (int j = 0; j < v; ++j) {
      if (s < motions[j].first) continue;
      for (int i = 0; i < d; ++i) {
        const float r = Sigmoid(gi(i, j) + gh(i, j));
        const float z = Sigmoid(gi(d + i, j) + gh(d + i, j));
        const float n = std::tanh(gi(2 * d + i, j) + r * gh(2 * d + i, j));
        h(i, j) = (1.0f - z) * n + z * h(i, j);
      }
    }
  }
  return h;
}

// One GAT layer on the star graph target <- {target} U neighbours (column 0 is the target).
Vector RunGat(const GatParams& gat, const Matrix& h) {
  const int d = static_cast<int>(h.rows()), n = static_cast<int>(h.cols());
  const int heads = static_cast<int>(gat.w.size());
  Vector agg = Vector::Zero(d);
  for (int p = 0; p < heads; ++p) {
    Matrix wh = gat.w[p] * h;  // D x (1+N)
    const float self = gat.a.row(p).head(d).dot(wh.col(0));
    Vector e(n);
    for (int j = 0; j < n; ++j) {
      const float v = self + gat.a.row(p).tail(d).dot(wh.col(j));
      e[j] = v > 0 ? v : 0.2f * v;  // LeakyReLU(0.2)
    }
    const float mx = e.maxCoeff();
    Vector w = (e.array() - mx).exp();
    w /= w.sum();
    agg.noalias() += wh * w;
  }
  agg = agg / static_cast<float>(heads) + gat.b;
  return agg.unaryExpr([](float x) { return x > 0 ? x : std::expm1(x); });  // ELU
}

}  // namespace

SceneContext EncodeScene(const ModelParams& p, const Scene& scene) {
  const ModelConfig& cfg = p.config;
  const int d = cfg.hidden_dim, t = cfg.history_offsets(), c = cfg.channels;
  const int n = static_cast<int>(scene.neighbours.size());
  SceneContext ctx;
  ctx.now = scene.target.back();
  ctx.num_neighbours = n;

  std::vector<Motion> motions;
  motions.push_back(ComputeMotion(scene.target, ctx.now, cfg));
  for (const auto& nb : scene.neighbours) motions.push_back(ComputeMotion(nb, ctx.now, cfg));
  Matrix h = RunGru(p.gru, motions, d, t);

  ctx.c = cfg.variant == Variant::kNoGat ? Vector(h.col(0)) : RunGat(p.gat, h);
  ctx.history = motions[0].offsets / static_cast<float>(cfg.offset_scale);
  ctx.last_offset = motions[0].offsets.row(t - 1).transpose();

  ctx.fuse_in = p.fuse_in.w_context * ctx.c;
  ctx.fuse_out = p.fuse_out.w_context * ctx.c;
  for (const auto& blk : p.blocks) ctx.gates.push_back(blk.gate.w_context * ctx.c);

  // Memory tokens M_j = W_m diag(sigmoid(W_g h_j + b_g)) [r_j; o_j], then each block's K, Z.
  Matrix mem(c, 2 * n);
  for (int j = 0; j < n; ++j) {
    const Point now_j = scene.neighbours[j].back();
    Matrix f(t + 1, 2);
    f(0, 0) = static_cast<float>((now_j.x - ctx.now.x) / cfg.length_scale);
    f(0, 1) = static_cast<float>((now_j.y - ctx.now.y) / cfg.length_scale);
    f.bottomRows(t) = motions[j + 1].offsets / static_cast<float>(cfg.offset_scale);
    Vector gate = (p.mem_gate_w * h.col(j + 1) + p.mem_gate_b).unaryExpr(&Sigmoid);
    mem.middleCols(2 * j, 2).noalias() = p.mem_proj * (gate.asDiagonal() * f);
  }
  for (const auto& blk : p.blocks) {
    ctx.mem_k.push_back(blk.w_k * mem);
    ctx.mem_z.push_back(blk.w_z * mem);
  }
  return ctx;
}

}  // namespace equidiff
