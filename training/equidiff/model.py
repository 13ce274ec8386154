"""EquiDiff (docs/model.md): context encoder, neighbour memory tokens and the denoiser.

Scenes come in as padded batches:
  target   (B, T_h, 2)      world-frame positions, oldest first, last = now
  nbr_pos  (B, N, T_h, 2)   neighbour positions aligned at the end (index T_h-1 = now)
  nbr_len  (B, N)           number of valid positions per neighbour (0 = no neighbour, else 2..T_h)
"""
import math

import torch
from torch import nn
import torch.nn.functional as F

from .layers import FlatBlock, VNBlock, VNLinear


def sinusoid(k, dim):
    half = dim // 2
    freqs = torch.exp(-math.log(10000.0) * torch.arange(half, dtype=torch.float64, device=k.device) / half)
    arg = k.to(torch.float64).unsqueeze(-1) * freqs
    return torch.cat([torch.sin(arg), torch.cos(arg)], -1).to(torch.float32)


def motion_features(pos, length, cfg):
    """pos (..., T_h, 2), length (...) -> offsets (..., T_h-1, 2) zeroed where invalid,
    GRU inputs (..., T_h-1, 2) = [speed / speed_scale, signed turning angle], valid mask."""
    t = cfg.history_offsets
    v = pos[..., 1:, :] - pos[..., :-1, :]
    first = cfg.history_len - length                       # index of the first valid offset
    idx = torch.arange(t, device=pos.device)
    valid = idx >= first.unsqueeze(-1)
    v = torch.where(valid.unsqueeze(-1), v, torch.zeros_like(v))
    speed = torch.linalg.norm(v, dim=-1) / cfg.dt
    prev = torch.cat([torch.zeros_like(v[..., :1, :]), v[..., :-1, :]], -2)
    cross = prev[..., 0] * v[..., 1] - prev[..., 1] * v[..., 0]
    dot = (prev * v).sum(-1)
    prev_speed = torch.cat([torch.zeros_like(speed[..., :1]), speed[..., :-1]], -1)
    turning = (idx > first.unsqueeze(-1)) & (speed >= cfg.min_speed) & (prev_speed >= cfg.min_speed)
    theta = torch.where(turning, torch.atan2(cross, dot), torch.zeros_like(dot))
    x = torch.stack([speed / cfg.speed_scale, theta], -1)
    return v, x, valid


def edge_features(target, nbr_pos, cfg):
    """Invariant geometry of each neighbour relative to the target (docs/model.md#gat-edge-geometry), positions
    already relative to the target now: (B, N, 5) = [|r|, r·u, u×r] / length_scale and
    [w·u, u×w] / offset_scale, with r the neighbour's position now, w its last offset minus the
    target's, and u the target's 1 s displacement over its safe norm (u -> 0 when it stands)."""
    d = target[:, -1] - target[:, -6]
    u = d / torch.sqrt((d * d).sum(-1, keepdim=True) + cfg.gat_heading_eps ** 2)
    u = u[:, None, :]
    r = nbr_pos[:, :, -1]
    w = (nbr_pos[:, :, -1] - nbr_pos[:, :, -2]) - (target[:, -1] - target[:, -2])[:, None, :]
    dot = lambda a: (a * u).sum(-1)                          # noqa: E731
    cross = lambda a: u[..., 0] * a[..., 1] - u[..., 1] * a[..., 0]   # noqa: E731
    dist = torch.sqrt((r * r).sum(-1))
    return torch.stack([dist / cfg.length_scale, dot(r) / cfg.length_scale, cross(r) / cfg.length_scale,
                        dot(w) / cfg.offset_scale, cross(w) / cfg.offset_scale], -1)


class ContextEncoder(nn.Module):
    """GRU per vehicle + one-layer GAT on the star graph (rotation invariant)."""

    def __init__(self, cfg):
        super().__init__()
        self.cfg = cfg
        d = cfg.hidden_dim
        self.gru = nn.GRUCell(2, d)
        if cfg.variant != "equidiff-ctx":
            p = cfg.gat_heads
            self.gat_w = nn.Parameter(torch.randn(p, d, d) / math.sqrt(d))
            self.gat_a = nn.Parameter(torch.randn(p, 2 * d) / math.sqrt(2 * d))
            self.gat_b = nn.Parameter(torch.zeros(d))
            if cfg.gat_edges:
                # Zero at start: the GAT begins as the paper's, so paper-GAT weights fine-tune into it.
                self.gat_e = nn.Parameter(torch.zeros(p, d, cfg.gat_edges))

    def run_gru(self, x, valid):
        """x (M, T, 2), valid (M, T): sequences aligned at the end; an inactive step keeps h."""
        h = x.new_zeros(x.shape[0], self.cfg.hidden_dim)
        for t in range(x.shape[1]):
            h = torch.where(valid[:, t:t + 1], self.gru(x[:, t], h), h)
        return h

    def gat(self, h0, hn, mask, edges):
        nodes = torch.cat([h0.unsqueeze(1), hn], 1)              # (B, 1+N, D)
        wh = torch.einsum("pde,bne->bpnd", self.gat_w, nodes)     # (B, P, 1+N, D)
        if self.cfg.gat_edges:   # the target's own edge is 0; padding slots are masked out below
            e_all = torch.cat([edges.new_zeros(edges.shape[0], 1, edges.shape[2]), edges], 1)
            wh = wh + torch.einsum("pdg,bng->bpnd", self.gat_e, e_all)
        d = self.cfg.hidden_dim
        e = (wh[:, :, :1] * self.gat_a[None, :, None, :d]).sum(-1) + \
            (wh * self.gat_a[None, :, None, d:]).sum(-1)           # (B, P, 1+N)
        e = F.leaky_relu(e, 0.2)
        full = torch.cat([torch.ones_like(mask[:, :1]), mask], 1)
        e = e.masked_fill(~full.unsqueeze(1), float("-inf"))
        alpha = torch.softmax(e, -1)
        agg = (alpha.unsqueeze(-1) * wh).sum(2).mean(1)
        return F.elu(agg + self.gat_b)

    def forward(self, tgt_x, tgt_valid, nbr_x, nbr_valid, nbr_mask, edges):
        b = nbr_mask.shape[0]
        # Only real neighbours go through the GRU (padding slots would be most of the work).
        xs = torch.cat([tgt_x, nbr_x[nbr_mask]], 0)
        vs = torch.cat([tgt_valid, nbr_valid[nbr_mask]], 0)
        h = self.run_gru(xs, vs)
        h0 = h[:b]
        hn = h.new_zeros(*nbr_mask.shape, h.shape[-1])
        hn[nbr_mask] = h[b:]
        c = h0 if self.cfg.variant == "equidiff-ctx" else self.gat(h0, hn, nbr_mask, edges)
        return c, hn


class EquiDiff(nn.Module):
    def __init__(self, cfg):
        super().__init__()
        cfg.validate()
        self.cfg = cfg
        d, c, t = cfg.hidden_dim, cfg.channels, cfg.history_offsets
        rows = cfg.future_len + t
        self.encoder = ContextEncoder(cfg)
        self.step_in = nn.Linear(cfg.step_embed_dim, d)
        self.step_out = nn.Linear(d, d)
        self.mem_gate = nn.Linear(d, t + 1)
        self.mem_proj = VNLinear(t + 1, c)
        self.fuse_in = nn.Linear(2 * d, rows)
        self.fuse_out = nn.Linear(2 * d, cfg.future_len)
        for fuse in (self.fuse_in, self.fuse_out):   # start as the identity scaling
            nn.init.normal_(fuse.weight, std=0.01)
            nn.init.ones_(fuse.bias)
        self.flat = cfg.variant == "equidiff-eq"
        if self.flat:
            self.lift = nn.Linear(2 * rows, 2 * c)
            self.blocks = nn.ModuleList(FlatBlock(cfg) for _ in range(cfg.blocks))
            self.out = nn.Linear(2 * c, 2 * cfg.future_len)
        else:
            self.lift = VNLinear(rows, c)
            self.blocks = nn.ModuleList(VNBlock(cfg) for _ in range(cfg.blocks))
            self.out = VNLinear(c, cfg.future_len)

    # ---- per scene -------------------------------------------------------------------
    def encode(self, target, nbr_pos, nbr_len):
        """-> dict with c (B,D), target offsets (B,T,2), memory keys/values per block."""
        cfg = self.cfg
        now = target[:, -1:, :]
        target = target - now
        nbr_pos = nbr_pos - now.unsqueeze(1)
        b = target.shape[0]
        tgt_len = torch.full((b,), cfg.history_len, dtype=torch.long, device=target.device)
        tgt_v, tgt_x, tgt_valid = motion_features(target, tgt_len, cfg)
        nbr_v, nbr_x, nbr_valid = motion_features(nbr_pos, nbr_len, cfg)
        nbr_mask = nbr_len > 0
        edges = edge_features(target, nbr_pos, cfg) if cfg.gat_edges else None
        c, hn = self.encoder(tgt_x, tgt_valid, nbr_x, nbr_valid, nbr_mask, edges)
        rel = nbr_pos[:, :, -1:, :] / cfg.length_scale
        feats = torch.cat([rel, nbr_v / cfg.offset_scale], 2)          # (B, N, T+1, 2)
        feats = torch.sigmoid(self.mem_gate(hn)).unsqueeze(-1) * feats
        mem = self.mem_proj(feats)                                      # (B, N, C, 2)
        mem = mem * nbr_mask[..., None, None]
        kv = [blk.memory_kv(mem) for blk in self.blocks]
        return {"c": c, "hist": tgt_v / cfg.offset_scale, "last_offset": tgt_v[:, -1],
                "mem_kv": kv, "mem_mask": nbr_mask}

    def select(self, ctx, rows):
        """Context of each row's scene: rows is a (R,) index into the scene batch."""
        return {"c": ctx["c"][rows], "hist": ctx["hist"][rows],
                "last_offset": ctx["last_offset"][rows], "mem_mask": ctx["mem_mask"][rows],
                "mem_kv": [(k[rows], z[rows]) for k, z in ctx["mem_kv"]]}

    # ---- per sample and step ---------------------------------------------------------
    def step_embedding(self, k):
        emb = sinusoid(k, self.cfg.step_embed_dim).to(self.step_in.weight.dtype)
        return self.step_out(F.silu(self.step_in(emb)))

    def denoise(self, y, k, ctx):
        """y (R, T_f, 2) noisy normalised futures, k (R,) steps, ctx already per row."""
        u = torch.cat([ctx["c"], self.step_embedding(k)], -1)
        x = torch.cat([y, ctx["hist"]], 1) * self.fuse_in(u).unsqueeze(-1)
        if self.flat:
            x = self.lift(x.flatten(1))
        else:
            x = self.lift(x)
        for blk, (mk, mz) in zip(self.blocks, ctx["mem_kv"]):
            x = blk(x, u, mk, mz, ctx["mem_mask"])
        e = self.out(x)
        if self.flat:
            e = e.reshape(-1, self.cfg.future_len, 2)
        return e * self.fuse_out(u).unsqueeze(-1)

    # ---- the diffused quantity ---------------------------------------------------------
    def to_x0(self, future, target):
        """future (B, T_f, 2) world positions -> normalised diffusion target x_0."""
        cfg = self.cfg
        prev = torch.cat([target[:, -1:], future[:, :-1]], 1)
        off = future - prev
        if cfg.parameterisation == "cv_residual":
            off = off - (target[:, -1:] - target[:, -2:-1])
        return off / cfg.future_scale

    def to_positions(self, x0, now, last_offset):
        """x0 (R, T_f, 2) -> world positions (R, T_f, 2); now (R, 2), last_offset (R, 2)."""
        off = x0 * self.cfg.future_scale
        if self.cfg.parameterisation == "cv_residual":
            off = off + last_offset.unsqueeze(1)
        return now.unsqueeze(1) + torch.cumsum(off, 1)
