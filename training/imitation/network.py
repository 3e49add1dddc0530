"""The policy head: candidates in, log-probabilities over them out.

Linear (continuous features standardised inside the model, plus the embedded candidate
kind) to 128 and ReLU, three Transformer encoder layers with ReZero residuals
(``x + a * f(x)``, ``a`` starting at 0, so training starts from the identity and needs no
warm-up or layer norm), a linear score per candidate and a masked log-softmax.

Heads: 8 of width 16. 128 does not divide into the paper's 12 heads; 12 heads would need
widths of 10.67, or 12 x 16 = 192 projected back to 128, which adds a third more attention
work per layer for no reason we could name on candidate sets of a few dozen rows. 8 x 16
splits 128 exactly, with the common head width of 16 and no extra projection.

Attention is written out (no ``nn.MultiheadAttention``) so that the ONNX graph is plain
MatMul/Softmax with a dynamic candidate axis. Invalid rows neither attend nor are
attended to, and their score is -1e9; row 0 (no action) is always valid when nothing
else is, so no softmax is empty.
"""

from __future__ import annotations

import math

import torch
from torch import nn

NEG = -1e9


class ReZeroLayer(nn.Module):
    def __init__(self, d: int, heads: int, ff: int):
        super().__init__()
        self.heads = heads
        self.qkv = nn.Linear(d, 3 * d)
        self.proj = nn.Linear(d, d)
        self.ff = nn.Sequential(nn.Linear(d, ff), nn.ReLU(), nn.Linear(ff, d))
        self.alpha = nn.Parameter(torch.zeros(1))

    def forward(self, x: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
        b, n, d = x.shape
        h = self.heads
        q, k, v = self.qkv(x).reshape(b, n, 3, h, d // h).permute(2, 0, 3, 1, 4)
        att = torch.softmax(q @ k.transpose(-1, -2) / math.sqrt(d // h) + bias, dim=-1)
        o = (att @ v).transpose(1, 2).reshape(b, n, d)
        x = x + self.alpha * self.proj(o)
        return x + self.alpha * self.ff(x)


class PolicyHead(nn.Module):
    # buffers (register_buffer), typed for the checker
    mean: torch.Tensor
    std: torch.Tensor

    def __init__(
        self,
        n_features: int,
        *,
        d: int = 128,
        layers: int = 3,
        heads: int = 8,
        ff: int = 256,
        n_kinds: int = 3,
        kind_dim: int = 16,
    ):
        super().__init__()
        self.config = {
            "n_features": n_features,
            "d": d,
            "layers": layers,
            "heads": heads,
            "ff": ff,
            "n_kinds": n_kinds,
            "kind_dim": kind_dim,
        }
        self.register_buffer("mean", torch.zeros(n_features))
        self.register_buffer("std", torch.ones(n_features))
        self.kind = nn.Embedding(n_kinds, kind_dim)
        self.inp = nn.Linear(n_features + kind_dim, d)
        self.layers = nn.ModuleList(ReZeroLayer(d, heads, ff) for _ in range(layers))
        self.score = nn.Linear(d, 1)

    def standardise(self, cont: torch.Tensor) -> torch.Tensor:
        return (cont - self.mean) / self.std

    def forward(self, cont: torch.Tensor, kind: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        x = torch.relu(self.inp(torch.cat([self.standardise(cont), self.kind(kind)], dim=-1)))
        bias = torch.where(mask, 0.0, NEG)[:, None, None, :]
        for layer in self.layers:
            x = layer(x, bias)
        return masked_log_probs(self.score(x).squeeze(-1), mask)


def masked_log_probs(logits: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Log-softmax over the valid rows of each set; a masked row gets ``NEG`` (finite: its
    probability is exactly 0, its entropy term 0) and no gradient."""
    return torch.log_softmax(torch.where(mask, logits, NEG), dim=-1)
