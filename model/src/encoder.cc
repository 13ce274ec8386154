#include "equidiff/noise_frame.h"
#include "equidiff/encoder.h"

#include <cmath>

#include "equidiff/gemm.h"

namespace equidiff {
namespace {

// Offsets and GRU inputs of one track. Slots are aligned at the end: a track of L points
// fills the last L-1 of T slots.
struct Motion {
  Matrix offsets;  // T x 2 (metres), zero before the first valid slot
  Matrix inputs;   // 2 x T: [speed / speed_scale, signed turning angle]
  int first = 0;   // first valid slot
};

Motion ComputeMotion(const std::vector<Point>& track, const ModelConfig& cfg) {
  const int t = cfg.history_offsets();
  Motion m;
  m.offsets = Matrix::Zero(t, 2);
  m.inputs = Matrix::Zero(2, t);
  m.first = t - (static_cast<int>(track.size()) - 1);
  std::vector<float> speed(t, 0.0f);
  for (size_t i = 1; i < track.size(); ++i) {
    const int slot = m.first + static_cast<int>(i) - 1;
    // Difference in double, then round: exact for huge world coordinates, within float
    // rounding of what the PyTorch twin computes from centred float32 positions, and the same
    // whichever vehicle the scene is centred on (which is what lets agents be encoded once).
    m.offsets(slot, 0) = static_cast<float>(track[i].x - track[i - 1].x);
    m.offsets(slot, 1) = static_cast<float>(track[i].y - track[i - 1].y);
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

// C x 2N keys (token j in columns 2j, 2j+1) to the token-major N x 2C layout of SceneContext::mem_kt.
Matrix TokenMajor(const Matrix& keys) {
  const int c = static_cast<int>(keys.rows()), n = static_cast<int>(keys.cols()) / 2;
  Matrix out(n, 2 * c);
  for (int d = 0; d < 2; ++d)
    for (int i = 0; i < c; ++i)
      for (int j = 0; j < n; ++j) out(j, d * c + i) = keys(i, 2 * j + d);
  return out;
}

// C = A B on the fixed-order kernel (B and C have an even number of columns).
void FixedOrderProduct(const Matrix& a, const Matrix& b, Matrix& c) {
  Gemm(a.data(), static_cast<int>(a.rows()), b.data(), static_cast<int>(b.rows()), c.data(),
       static_cast<int>(c.rows()), static_cast<int>(a.rows()), static_cast<int>(a.cols()), static_cast<int>(b.cols()));
}

// GRU over all vehicles at once (one column each); a column is updated only from its first
// valid slot on, so shorter histories start from h = 0 exactly as in the twin. The products
// run on the fixed-order kernel, so a column's result does not depend on the others; an odd
// count gets one idle padding column.
Matrix RunGru(const GruParams& g, const std::vector<Motion>& motions, int d, int t) {
  const int v = static_cast<int>(motions.size());
  const int cols = v + (v & 1);
  Matrix h = Matrix::Zero(d, cols), x = Matrix::Zero(2, cols), gi(3 * d, cols), gh(3 * d, cols);
  for (int s = 0; s < t; ++s) {
    for (int j = 0; j < v; ++j) x.col(j) = motions[j].inputs.col(s);
    FixedOrderProduct(g.w_ih, x, gi);
    gi.colwise() += g.b_ih;
    FixedOrderProduct(g.w_hh, h, gh);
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
  return h.leftCols(v);
}

// Invariant geometry of every neighbour relative to the target (docs/model.md#gat-edge-geometry), one column each
// after an all-zero column 0 for the target itself: [|r|, r.u, u x r] / length_scale and
// [w.u, u x w] / offset_scale, with r the neighbour's position now relative to the target's, w
// its last offset minus the target's, u the target's 1 s displacement over its safe norm.
// Dot and cross products of vectors that rotate together do not change under a rotation.
Matrix EdgeFeatures(const Scene& scene, const ModelConfig& cfg) {
  const int n = static_cast<int>(scene.neighbours.size());
  const auto& tg = scene.target;
  const size_t last = tg.size() - 1;
  const double dx = tg[last].x - tg[last - 5].x, dy = tg[last].y - tg[last - 5].y;
  const double norm = std::sqrt(dx * dx + dy * dy + cfg.gat_heading_eps * cfg.gat_heading_eps);
  const double ux = dx / norm, uy = dy / norm;
  const double tvx = tg[last].x - tg[last - 1].x, tvy = tg[last].y - tg[last - 1].y;
  Matrix e = Matrix::Zero(kGatEdgeFeatures, n + 1);
  for (int j = 0; j < n; ++j) {
    const auto& nb = scene.neighbours[j];
    const size_t l = nb.size() - 1;
    const double rx = nb[l].x - tg[last].x, ry = nb[l].y - tg[last].y;
    const double wx = (nb[l].x - nb[l - 1].x) - tvx, wy = (nb[l].y - nb[l - 1].y) - tvy;
    e(0, j + 1) = static_cast<float>(std::sqrt(rx * rx + ry * ry) / cfg.length_scale);
    e(1, j + 1) = static_cast<float>((rx * ux + ry * uy) / cfg.length_scale);
    e(2, j + 1) = static_cast<float>((ux * ry - uy * rx) / cfg.length_scale);
    e(3, j + 1) = static_cast<float>((wx * ux + wy * uy) / cfg.offset_scale);
    e(4, j + 1) = static_cast<float>((ux * wy - uy * wx) / cfg.offset_scale);
  }
  return e;
}

// One GAT layer on the star graph target <- {target} U neighbours (column 0 is the target).
// `edges` (kGatEdgeFeatures x (1+N)) is used only when the GAT has edge weights.
Vector RunGat(const GatParams& gat, const Matrix& h, const Matrix& edges) {
  const int d = static_cast<int>(h.rows()), n = static_cast<int>(h.cols());
  const int heads = static_cast<int>(gat.w.size());
  Vector agg = Vector::Zero(d);
  for (int p = 0; p < heads; ++p) {
    Matrix wh = gat.w[p] * h;  // D x (1+N)
    if (!gat.e.empty()) wh.noalias() += gat.e[p] * edges;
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

std::vector<AgentEncoding> EncodeAgents(const ModelParams& p, const std::vector<const std::vector<Point>*>& tracks) {
  const ModelConfig& cfg = p.config;
  std::vector<Motion> motions;
  motions.reserve(tracks.size());
  for (const auto* track : tracks) motions.push_back(ComputeMotion(*track, cfg));
  const Matrix h = RunGru(p.gru, motions, cfg.hidden_dim, cfg.history_offsets());
  std::vector<AgentEncoding> out(tracks.size());
  for (size_t j = 0; j < tracks.size(); ++j) {
    out[j].offsets = std::move(motions[j].offsets);
    out[j].h = h.col(static_cast<int>(j));
  }
  return out;
}

SceneContext AssembleContext(const ModelParams& p, const Scene& scene, const AgentEncoding& target,
                             const std::vector<const AgentEncoding*>& neighbours) {
  const ModelConfig& cfg = p.config;
  const int d = cfg.hidden_dim, t = cfg.history_offsets(), c = cfg.channels;
  const int n = static_cast<int>(scene.neighbours.size());
  SceneContext ctx;
  ctx.now = scene.target.back();
  ctx.noise_frame = TargetNoiseFrame(scene.target);
  ctx.num_neighbours = n;

  Matrix h(d, n + 1);  // column 0: the target
  h.col(0) = target.h;
  for (int j = 0; j < n; ++j) h.col(j + 1) = neighbours[j]->h;
  if (cfg.variant == Variant::kNoGat) {
    ctx.c = h.col(0);
  } else {
    ctx.c = RunGat(p.gat, h, cfg.gat_edges ? EdgeFeatures(scene, cfg) : Matrix());
  }
  ctx.history = target.offsets / static_cast<float>(cfg.offset_scale);
  ctx.last_offset = target.offsets.row(t - 1).transpose();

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
    f.bottomRows(t) = neighbours[j]->offsets / static_cast<float>(cfg.offset_scale);
    Vector gate = (p.mem_gate_w * h.col(j + 1) + p.mem_gate_b).unaryExpr(&Sigmoid);
    mem.middleCols(2 * j, 2).noalias() = p.mem_proj * (gate.asDiagonal() * f);
  }
  for (const auto& blk : p.blocks) {
    ctx.mem_kt.push_back(TokenMajor(blk.w_k * mem));
    ctx.mem_z.push_back(blk.w_z * mem);
  }
  return ctx;
}

SceneContext EncodeScene(const ModelParams& p, const Scene& scene) {
  std::vector<const std::vector<Point>*> tracks{&scene.target};
  for (const auto& nb : scene.neighbours) tracks.push_back(&nb);
  const std::vector<AgentEncoding> agents = EncodeAgents(p, tracks);
  std::vector<const AgentEncoding*> neighbours;
  for (size_t j = 1; j < agents.size(); ++j) neighbours.push_back(&agents[j]);
  return AssembleContext(p, scene, agents[0], neighbours);
}

}  // namespace equidiff
