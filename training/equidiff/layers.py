"""Vector-neuron layers (docs/model.md#denoiser). A vector feature is a (..., C, 2) tensor: one 2-D vector
per channel. Learned maps mix channels only and have no bias, so V R maps to f(V) R."""
import math

import torch
from torch import nn


class VNLinear(nn.Module):
    def __init__(self, cin, cout):
        super().__init__()
        self.weight = nn.Parameter(torch.empty(cout, cin))
        nn.init.kaiming_uniform_(self.weight, a=math.sqrt(5))

    def forward(self, v):
        return torch.matmul(self.weight, v)


class VNLayerNorm(nn.Module):
    """V_c / n_c * LayerNorm(n)_c with the safe norm n_c = sqrt(|V_c|^2 + eps_n^2)."""

    def __init__(self, channels, norm_eps, ln_eps):
        super().__init__()
        self.norm_eps = norm_eps
        self.ln = nn.LayerNorm(channels, eps=ln_eps)

    def forward(self, v):
        n = torch.sqrt((v * v).sum(-1) + self.norm_eps ** 2)
        return v / n.unsqueeze(-1) * self.ln(n).unsqueeze(-1)


class VNReLU(nn.Module):
    """q = W1 V, k = U V; keep q where <q,k> >= 0, else remove its component along k."""

    def __init__(self, channels, eps):
        super().__init__()
        self.w1 = VNLinear(channels, channels)
        self.u = VNLinear(channels, channels)
        self.eps = eps

    def forward(self, v):
        q, k = self.w1(v), self.u(v)
        dot = (q * k).sum(-1, keepdim=True)
        kk = (k * k).sum(-1, keepdim=True)
        return torch.where(dot >= 0, q, q - dot / (kk + self.eps) * k)


class VNBlock(nn.Module):
    """Pre-norm VN transformer block with adaLN-Zero gates from u = [c; tau_k]."""

    def __init__(self, cfg):
        super().__init__()
        c = cfg.channels
        self.heads = cfg.heads
        self.ln1 = VNLayerNorm(c, cfg.norm_eps, cfg.layernorm_eps)
        self.ln2 = VNLayerNorm(c, cfg.norm_eps, cfg.layernorm_eps)
        self.wq, self.wk, self.wz, self.wo = (VNLinear(c, c) for _ in range(4))
        self.relu = VNReLU(c, cfg.vnrelu_eps)
        self.w2 = VNLinear(c, c)
        self.gate = nn.Linear(2 * cfg.hidden_dim, 2 * c)
        nn.init.zeros_(self.gate.weight)
        nn.init.zeros_(self.gate.bias)

    def memory_kv(self, mem):
        """Keys and values of the neighbour memory tokens: once per scene, not per step."""
        return self.wk(mem), self.wz(mem)

    def forward(self, x, u, mem_k, mem_z, mem_mask):
        """x (R,C,2); u (R,2D); mem_k/mem_z (R,N,C,2); mem_mask (R,N) True = real token."""
        r, c, _ = x.shape
        h, g = self.heads, c // self.heads
        a, m = self.gate(u).chunk(2, dim=-1)
        xt = self.ln1(x)
        q = self.wq(xt).reshape(r, 1, h, g, 2)
        keys = torch.cat([self.wk(xt).unsqueeze(1), mem_k], 1).reshape(r, -1, h, g, 2)
        vals = torch.cat([self.wz(xt).unsqueeze(1), mem_z], 1).reshape(r, -1, h, g, 2)
        score = (q * keys).sum((-1, -2)) / math.sqrt(2 * g)           # (R, S, H)
        mask = torch.cat([torch.ones_like(mem_mask[:, :1]), mem_mask], 1)
        score = score.masked_fill(~mask.unsqueeze(-1), float("-inf"))
        att = torch.softmax(score, dim=1)
        out = (att.unsqueeze(-1).unsqueeze(-1) * vals).sum(1).reshape(r, c, 2)
        x = x + a.unsqueeze(-1) * self.wo(out)
        return x + m.unsqueeze(-1) * self.w2(self.relu(self.ln2(x)))


class FlatBlock(nn.Module):
    """EquiDiff-Eq ablation: an ordinary pre-LN transformer block on the same tokens, each
    C x 2 token flattened to 2C features (biases, x/y mixing: not equivariant)."""

    def __init__(self, cfg):
        super().__init__()
        f = 2 * cfg.channels
        self.heads = cfg.heads
        self.ln1 = nn.LayerNorm(f, eps=cfg.layernorm_eps)
        self.ln2 = nn.LayerNorm(f, eps=cfg.layernorm_eps)
        self.wq, self.wk, self.wz, self.wo = (nn.Linear(f, f) for _ in range(4))
        self.w1 = nn.Linear(f, f)
        self.w2 = nn.Linear(f, f)
        self.gate = nn.Linear(2 * cfg.hidden_dim, f)
        nn.init.zeros_(self.gate.weight)
        nn.init.zeros_(self.gate.bias)

    def memory_kv(self, mem):
        flat = mem.flatten(-2)
        return self.wk(flat), self.wz(flat)

    def forward(self, x, u, mem_k, mem_z, mem_mask):
        r, f = x.shape
        h, g = self.heads, f // self.heads
        a, m = self.gate(u).chunk(2, dim=-1)
        xt = self.ln1(x)
        q = self.wq(xt).reshape(r, 1, h, g)
        keys = torch.cat([self.wk(xt).unsqueeze(1), mem_k], 1).reshape(r, -1, h, g)
        vals = torch.cat([self.wz(xt).unsqueeze(1), mem_z], 1).reshape(r, -1, h, g)
        score = (q * keys).sum(-1) / math.sqrt(g)
        mask = torch.cat([torch.ones_like(mem_mask[:, :1]), mem_mask], 1)
        score = score.masked_fill(~mask.unsqueeze(-1), float("-inf"))
        att = torch.softmax(score, dim=1)
        out = (att.unsqueeze(-1) * vals).sum(1).reshape(r, f)
        x = x + a.repeat(1, 2) * self.wo(out)
        return x + m.repeat(1, 2) * self.w2(torch.relu(self.w1(self.ln2(x))))
