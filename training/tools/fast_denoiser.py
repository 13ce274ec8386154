"""The twin's denoiser rewritten for speed, computing the same function as EquiDiff.denoise
(checked against it by bench_twin.py and export_onnx.py).

What changes, and why (docs/benchmarks.md#denoiser):
- Vector features are stored channels last, (S, G, 2, C), so every channel-mixing map of all
  rows is one GEMM instead of a batch of tiny (C x C)(C x 2) products.
- Rows are grouped by scene, G rows per scene, and the per-scene context stays per scene: the
  memory tokens are read once per scene by a batched matmul instead of being gathered per row.
- The linear maps of u = [c; tau_k] are split as the C++ engine splits them: a per-scene part
  W_c c (scene_inputs) plus a per-step table W_tau tau_k + b over every k (a graph constant),
  so no double-precision sinusoid remains in the graph (ONNX Runtime has no double Cos).
Only the vector-neuron denoiser (variants equidiff and equidiff-ctx) is covered.

Inputs (S scenes, G rows each, R = S * G, n memory tokens per scene, L blocks):
  y (R, T_f, 2), k (R,) int64, hist (S, T_h-1, 2), fuse_in_c (S, T_f + T_h-1),
  fuse_out_c (S, T_f), gate_c (L, S, 2C), mem_k (L, S, H, 2C/H, n), mem_z (L, S, H, n, 2C/H),
  mem_bias (S, n): 0 for a real token, -inf for padding.
"""
import math

import torch
from torch import nn
import torch.nn.functional as F

INPUT_NAMES = ["y", "k", "hist", "fuse_in_c", "fuse_out_c", "gate_c", "mem_k", "mem_z", "mem_bias"]


def _split(lin, d):
    """nn.Linear on [c; tau] -> (weight on c, weight on tau, bias)."""
    return lin.weight[:, :d], lin.weight[:, d:], lin.bias


class GroupedDenoiser(nn.Module):
    def __init__(self, model):
        super().__init__()
        cfg = model.cfg
        if model.flat:
            raise ValueError("GroupedDenoiser covers the vector-neuron denoiser only")
        self.cfg, self.model = cfg, model
        d = cfg.hidden_dim
        with torch.no_grad():
            tau = model.step_embedding(torch.arange(cfg.diffusion_steps))      # (K, D)
            tab = lambda lin: tau @ _split(lin, d)[1].T + lin.bias             # noqa: E731
            self.register_buffer("fuse_in_tab", tab(model.fuse_in))
            self.register_buffer("fuse_out_tab", tab(model.fuse_out))
            self.register_buffer("gate_tab", torch.stack([tab(b.gate) for b in model.blocks]))
            # Transposed for channels-last products; one GEMM for q, k and z and one for VNReLU's
            # W_1 and U, as in the C++ engine.
            t = lambda *ws: torch.cat(ws).T.contiguous()                       # noqa: E731
            self.register_buffer("lift_t", t(model.lift.weight))
            self.register_buffer("out_t", t(model.out.weight))
            for i, b in enumerate(model.blocks):
                self.register_buffer(f"w_qkz{i}", t(b.wq.weight, b.wk.weight, b.wz.weight))
                self.register_buffer(f"w_1u{i}", t(b.relu.w1.weight, b.relu.u.weight))
                self.register_buffer(f"w_o{i}", t(b.wo.weight))
                self.register_buffer(f"w_2{i}", t(b.w2.weight))

    def _ln(self, x, ln):
        """VNLayerNorm on channels-last x (..., 2, C)."""
        n = torch.sqrt((x * x).sum(-2) + self.cfg.norm_eps ** 2)
        return x * (F.layer_norm(n, n.shape[-1:], ln.ln.weight, ln.ln.bias, ln.ln.eps) / n).unsqueeze(-2)

    def _attention(self, qkz, mk, mz, bias):
        """qkz (S, G, 2, 3C) -> (S, G, 2, C): softmax over the row's own token and its scene's."""
        s, g_rows = qkz.shape[:2]
        c, h = self.cfg.channels, self.cfg.heads   # config ints: constants in a traced graph
        g = c // h
        # (S, G, 2, 3, H, g) -> per head, the row's 2 x g vector features flattened: (S, H, G, 2g).
        heads = qkz.reshape(s, g_rows, 2, 3, h, g).permute(3, 0, 4, 1, 2, 5).reshape(3, s, h, g_rows, 2 * g)
        q, k_self, z_self = heads[0], heads[1], heads[2]
        scale = 1.0 / math.sqrt(2 * g)
        own = (q * k_self).sum(-1, keepdim=True) * scale                        # (S, H, G, 1)
        mem = torch.matmul(q, mk) * scale + bias[:, None, None, :]             # (S, H, G, n)
        att = torch.softmax(torch.cat([own, mem], -1), -1)
        out = att[..., :1] * z_self + torch.matmul(att[..., 1:], mz)          # (S, H, G, 2g)
        return out.reshape(s, h, g_rows, 2, g).permute(0, 2, 3, 1, 4).reshape(s, g_rows, 2, c)

    def _relu(self, q1u):
        q, k = q1u.chunk(2, -1)
        dot = (q * k).sum(-2, keepdim=True)
        kk = (k * k).sum(-2, keepdim=True)
        return torch.where(dot >= 0, q, q - dot / (kk + self.cfg.vnrelu_eps) * k)

    def forward(self, y, k, hist, fuse_in_c, fuse_out_c, gate_c, mem_k, mem_z, mem_bias):
        cfg = self.cfg
        s = hist.shape[0]
        rows = y.shape[0]
        g_rows = rows // s
        c = cfg.channels
        gain = fuse_in_c.unsqueeze(1) + self.fuse_in_tab[k].reshape(s, g_rows, -1)          # (S, G, T_in)
        x = torch.cat([y.reshape(s, g_rows, -1, 2), hist.unsqueeze(1).expand(-1, g_rows, -1, -1)], 2)
        x = (x * gain.unsqueeze(-1)).transpose(-1, -2) @ self.lift_t                       # (S, G, 2, C)
        for i, blk in enumerate(self.model.blocks):
            gate = gate_c[i].unsqueeze(1) + self.gate_tab[i][k].reshape(s, g_rows, -1)      # (S, G, 2C)
            a, m = gate[..., :c].unsqueeze(-2), gate[..., c:].unsqueeze(-2)
            qkz = self._ln(x, blk.ln1) @ getattr(self, f"w_qkz{i}")
            x = x + a * (self._attention(qkz, mem_k[i], mem_z[i], mem_bias) @ getattr(self, f"w_o{i}"))
            relu = self._relu(self._ln(x, blk.ln2) @ getattr(self, f"w_1u{i}"))
            x = x + m * (relu @ getattr(self, f"w_2{i}"))
        e = (x @ self.out_t).transpose(-1, -2)                                              # (S, G, T_f, 2)
        gain = fuse_out_c.unsqueeze(1) + self.fuse_out_tab[k].reshape(s, g_rows, -1)
        return (e * gain.unsqueeze(-1)).reshape(rows, cfg.future_len, 2)


def scene_inputs(model, ctx, n):
    """Per-scene inputs of GroupedDenoiser from model.encode's ctx, memory cut to its first n slots
    (the benchmark's scenes have exactly n neighbours; a padded slot would get -inf in mem_bias)."""
    cfg = model.cfg
    d, h = cfg.hidden_dim, cfg.heads
    c = ctx["c"]
    part = lambda lin: c @ _split(lin, d)[0].T                                  # noqa: E731
    s, g = c.shape[0], cfg.channels // h

    def heads(m):   # (S, N, C, 2) -> (S, H, n, 2g), flattened in the order _attention uses
        return m[:, :n].transpose(-1, -2).reshape(s, n, 2, h, g).permute(0, 3, 1, 2, 4).reshape(s, h, n, 2 * g)
    mem_k = torch.stack([heads(mk).transpose(-1, -2) for mk, _ in ctx["mem_kv"]]).contiguous()
    mem_z = torch.stack([heads(mz) for _, mz in ctx["mem_kv"]]).contiguous()
    bias = torch.zeros(s, n).masked_fill(~ctx["mem_mask"][:, :n], float("-inf"))
    return (ctx["hist"].contiguous(), part(model.fuse_in), part(model.fuse_out),
            torch.stack([part(b.gate) for b in model.blocks]), mem_k, mem_z, bias)


def bench_case(model, n, rows, seed=0):
    """The benchmark's scenes: a straight target and n neighbours per scene, 20 rows per scene
    (one row for rows = 1), every row at step 100. -> (per-scene ctx, rows per scene, y, k)."""
    cfg = model.cfg
    gen = torch.Generator().manual_seed(seed)
    per = min(rows, 20)
    scenes = rows // per
    t = torch.arange(15, dtype=torch.float32)
    target = torch.stack([torch.zeros(15), -28 + 2 * t], -1).expand(scenes, 15, 2).contiguous()
    nbr = torch.randn(scenes, cfg.max_neighbours, 1, 2, generator=gen) * 10 + target[:, None]
    length = torch.zeros(scenes, cfg.max_neighbours, dtype=torch.long)
    length[:, :n] = 15
    ctx = model.encode(target, nbr.expand(-1, -1, 15, -1).contiguous(), length)
    y = torch.randn(rows, cfg.future_len, 2, generator=gen)
    return ctx, per, y, torch.full((rows,), 100, dtype=torch.long)


def randomise_gates(model, seed=1):
    """The random-initialised benchmark weights have adaLN-Zero gates (all zero), which would hide
    any error in the blocks from a comparison: a copy with random gates exercises them."""
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for b in model.blocks:
            b.gate.weight.copy_(torch.randn(b.gate.weight.shape, generator=gen) * 0.05)
            b.gate.bias.copy_(torch.randn(b.gate.bias.shape, generator=gen) * 0.5)
    return model
