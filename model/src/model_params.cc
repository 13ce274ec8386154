#include "equidiff/model_params.h"

#include <cmath>
#include <set>

#include "absl/strings/str_cat.h"

namespace equidiff {
namespace {

// Takes tensors by name, checking shapes and remembering which were used.
class Binder {
 public:
  explicit Binder(const SafetensorsFile& f) : file_(f) {}

  absl::StatusOr<Matrix> Mat(const std::string& name, int rows, int cols) {
    auto t = Get(name, {rows, cols});
    if (!t.ok()) return t.status();
    return Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
        (*t)->values.data(), rows, cols);
  }
  absl::StatusOr<Vector> Vec(const std::string& name, int n) {
    auto t = Get(name, {n});
    if (!t.ok()) return t.status();
    return Eigen::Map<const Vector>((*t)->values.data(), n);
  }
  absl::StatusOr<const TensorData*> Get(const std::string& name, std::vector<int64_t> shape) {
    used_.insert(name);
    auto it = file_.tensors.find(name);
    if (it == file_.tensors.end())
      return absl::InvalidArgumentError(
          absl::StrCat("weights: missing tensor '", name, "' (expected shape ", ShapeString(shape), ")"));
    if (it->second.shape != shape)
      return absl::InvalidArgumentError(absl::StrCat("weights: tensor '", name, "' has shape ",
                                                     ShapeString(it->second.shape), ", expected ",
                                                     ShapeString(shape)));
    // A NaN or Inf weight would make every prediction NaN: refuse the file at load instead.
    const std::vector<float>& v = it->second.values;
    for (size_t i = 0; i < v.size(); ++i)
      if (!std::isfinite(v[i]))
        return absl::InvalidArgumentError(absl::StrCat("weights: tensor '", name, "' holds a non-finite value (",
                                                       v[i], ") at flat index ", i));
    return &it->second;
  }
  absl::Status CheckNoExtra() const {
    for (const auto& [name, _] : file_.tensors)
      if (!used_.count(name))
        return absl::InvalidArgumentError(absl::StrCat("weights: unexpected tensor '", name,
                                                       "' (not part of this model config)"));
    return absl::OkStatus();
  }

 private:
  const SafetensorsFile& file_;
  std::set<std::string> used_;
};

#define EQD_ASSIGN(lhs, expr)          \
  do {                                 \
    auto _v = (expr);                  \
    if (!_v.ok()) return _v.status();  \
    lhs = std::move(*_v);              \
  } while (0)

Vector Sinusoid(int k, int dim) {
  const int half = dim / 2;
  Vector e(dim);
  for (int i = 0; i < half; ++i) {
    double freq = std::exp(-std::log(10000.0) * i / half);
    e[i] = static_cast<float>(std::sin(k * freq));
    e[half + i] = static_cast<float>(std::cos(k * freq));
  }
  return e;
}

absl::StatusOr<ContextStepLinear> BindContextStep(Binder& b, const std::string& prefix, int out,
                                                  const Matrix& tau) {
  const int d = static_cast<int>(tau.rows());
  Matrix w;
  Vector bias;
  EQD_ASSIGN(w, b.Mat(prefix + ".weight", out, 2 * d));
  EQD_ASSIGN(bias, b.Vec(prefix + ".bias", out));
  ContextStepLinear l;
  l.w_context = w.leftCols(d);
  l.step_table = (w.rightCols(d) * tau).colwise() + bias;
  return l;
}

}  // namespace

absl::StatusOr<ModelParams> BindModelParams(const SafetensorsFile& file, const ModelConfig& cfg) {
  if (cfg.variant == Variant::kFlat)
    return absl::UnimplementedError(
        "weights: variant 'equidiff-eq' (the non-equivariant ablation) runs in the PyTorch twin only");
  Binder b(file);
  ModelParams p;
  p.config = cfg;
  const int d = cfg.hidden_dim, c = cfg.channels, t = cfg.history_offsets(), k = cfg.diffusion_steps;
  EQD_ASSIGN(p.gru.w_ih, b.Mat("encoder.gru.weight_ih", 3 * d, 2));
  EQD_ASSIGN(p.gru.w_hh, b.Mat("encoder.gru.weight_hh", 3 * d, d));
  EQD_ASSIGN(p.gru.b_ih, b.Vec("encoder.gru.bias_ih", 3 * d));
  EQD_ASSIGN(p.gru.b_hh, b.Vec("encoder.gru.bias_hh", 3 * d));
  if (cfg.variant == Variant::kEquiDiff) {
    const TensorData* w;
    EQD_ASSIGN(w, b.Get("encoder.gat_w", {cfg.gat_heads, d, d}));
    for (int h = 0; h < cfg.gat_heads; ++h)
      p.gat.w.push_back(Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
          w->values.data() + static_cast<size_t>(h) * d * d, d, d));
    EQD_ASSIGN(p.gat.a, b.Mat("encoder.gat_a", cfg.gat_heads, 2 * d));
    EQD_ASSIGN(p.gat.b, b.Vec("encoder.gat_b", d));
    if (cfg.gat_edges) {
      const TensorData* e;
      EQD_ASSIGN(e, b.Get("encoder.gat_e", {cfg.gat_heads, d, cfg.gat_edges}));
      for (int h = 0; h < cfg.gat_heads; ++h)
        p.gat.e.push_back(Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
            e->values.data() + static_cast<size_t>(h) * d * cfg.gat_edges, d, cfg.gat_edges));
    }
  }
  // Step embedding tau_k = step_out(SiLU(step_in(sinusoid(k)))), tabulated for every k.
  Matrix step_in_w, step_out_w;
  Vector step_in_b, step_out_b;
  EQD_ASSIGN(step_in_w, b.Mat("step_in.weight", d, cfg.step_embed_dim));
  EQD_ASSIGN(step_in_b, b.Vec("step_in.bias", d));
  EQD_ASSIGN(step_out_w, b.Mat("step_out.weight", d, d));
  EQD_ASSIGN(step_out_b, b.Vec("step_out.bias", d));
  p.step_embeddings.resize(d, k);
  for (int i = 0; i < k; ++i) {
    Vector h = step_in_w * Sinusoid(i, cfg.step_embed_dim) + step_in_b;
    h = h.array() / (1.0f + (-h.array()).exp());  // SiLU
    p.step_embeddings.col(i) = step_out_w * h + step_out_b;
  }
  EQD_ASSIGN(p.mem_gate_w, b.Mat("mem_gate.weight", t + 1, d));
  EQD_ASSIGN(p.mem_gate_b, b.Vec("mem_gate.bias", t + 1));
  EQD_ASSIGN(p.mem_proj, b.Mat("mem_proj.weight", c, t + 1));
  EQD_ASSIGN(p.fuse_in, BindContextStep(b, "fuse_in", cfg.input_rows(), p.step_embeddings));
  EQD_ASSIGN(p.fuse_out, BindContextStep(b, "fuse_out", cfg.future_len, p.step_embeddings));
  EQD_ASSIGN(p.lift, b.Mat("lift.weight", c, cfg.input_rows()));
  for (int l = 0; l < cfg.blocks; ++l) {
    const std::string pre = absl::StrCat("blocks.", l, ".");
    BlockParams blk;
    EQD_ASSIGN(blk.ln1_gamma, b.Vec(pre + "ln1.ln.weight", c));
    EQD_ASSIGN(blk.ln1_beta, b.Vec(pre + "ln1.ln.bias", c));
    EQD_ASSIGN(blk.ln2_gamma, b.Vec(pre + "ln2.ln.weight", c));
    EQD_ASSIGN(blk.ln2_beta, b.Vec(pre + "ln2.ln.bias", c));
    Matrix wq, w1, u;
    EQD_ASSIGN(wq, b.Mat(pre + "wq.weight", c, c));
    EQD_ASSIGN(blk.w_k, b.Mat(pre + "wk.weight", c, c));
    EQD_ASSIGN(blk.w_z, b.Mat(pre + "wz.weight", c, c));
    EQD_ASSIGN(blk.w_o, b.Mat(pre + "wo.weight", c, c));
    EQD_ASSIGN(w1, b.Mat(pre + "relu.w1.weight", c, c));
    EQD_ASSIGN(u, b.Mat(pre + "relu.u.weight", c, c));
    EQD_ASSIGN(blk.w_2, b.Mat(pre + "w2.weight", c, c));
    blk.w_qkz.resize(3 * c, c);
    blk.w_qkz << wq, blk.w_k, blk.w_z;
    blk.w_1u.resize(2 * c, c);
    blk.w_1u << w1, u;
    EQD_ASSIGN(blk.gate, BindContextStep(b, pre + "gate", 2 * c, p.step_embeddings));
    p.blocks.push_back(std::move(blk));
  }
  EQD_ASSIGN(p.out, b.Mat("out.weight", cfg.future_len, c));
  if (auto s = b.CheckNoExtra(); !s.ok()) return s;
  return p;
}

}  // namespace equidiff
