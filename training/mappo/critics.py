"""The critics: MAPPO's centralized one with a GRU across the episode, IPPO's local ones.

* :class:`CentralCritic` (MAPPO): the env's global state (``WarehouseEnv.state()``: the
  warehouse, every station and robot, which agent is asked) and the simulated time since
  the previous decision, standardised with running statistics, through an MLP encoder, a
  GRU across the episode's decisions and a value head. Trained with truncated BPTT on
  chunks whose initial hidden states were stored by a pass over the whole episode.
* :class:`LocalCritics` (IPPO, the ablation): one MLP per agent on that agent's own
  observation only (its rows' standardised features, mean- and max-pooled over the valid
  rows, and their count); no global state, no memory.
"""

from __future__ import annotations

import torch
from torch import nn


class RunningNorm(nn.Module):
    """Feature standardisation with statistics updated from rollouts (kept in the state dict)."""

    # buffers (register_buffer), typed for the checker
    mean: torch.Tensor
    var: torch.Tensor
    count: torch.Tensor

    def __init__(self, size: int):
        super().__init__()
        self.register_buffer("mean", torch.zeros(size))
        self.register_buffer("var", torch.ones(size))
        self.register_buffer("count", torch.tensor(1e-4))

    @torch.no_grad()
    def update(self, x: torch.Tensor) -> None:
        b_mean, b_var, b_count = x.mean(0), x.var(0, unbiased=False), x.shape[0]
        delta, total = b_mean - self.mean, self.count + b_count
        self.mean += delta * b_count / total
        self.var = (self.var * self.count + b_var * b_count + delta**2 * self.count * b_count / total) / total
        self.count = total

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return ((x - self.mean) / (self.var.sqrt() + 1e-6)).clamp(-10, 10)


class CentralCritic(nn.Module):
    def __init__(self, state_size: int, hidden: int = 128):
        super().__init__()
        self.norm = RunningNorm(state_size + 1)
        self.encoder = nn.Sequential(nn.Linear(state_size + 1, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU())
        self.gru = nn.GRU(hidden, hidden, batch_first=True)
        self.value = nn.Linear(hidden, 1)
        self.hidden = hidden

    def inputs(self, state: torch.Tensor, dt: torch.Tensor) -> torch.Tensor:
        return torch.cat([state, dt[..., None]], dim=-1)

    def forward(self, state: torch.Tensor, dt: torch.Tensor, h0: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``state`` [b, t, S], ``dt`` [b, t], ``h0`` [b, H] -> (values [b, t], hidden after each step [b, t, H])."""
        x = self.encoder(self.norm(self.inputs(state, dt)))
        out, _ = self.gru(x, h0[None].contiguous())
        return self.value(out).squeeze(-1), out


def pooled(cont: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """[b, n, F] rows and their mask -> [b, 2F + 1]: mean and max over the valid rows, their count."""
    m = mask[..., None].float()
    count = m.sum(1).clamp(min=1.0)
    mean = (cont * m).sum(1) / count
    biggest = torch.where(mask[..., None], cont, torch.full_like(cont, -1e4)).max(1).values
    return torch.cat([mean, biggest, torch.log1p(count)], dim=-1)


class LocalCritics(nn.Module):
    def __init__(self, n_features: dict[str, int], hidden: int = 128):
        super().__init__()
        self.agents = list(n_features)
        self.norm = nn.ModuleDict({a: RunningNorm(2 * f + 1) for a, f in n_features.items()})
        self.mlp = nn.ModuleDict(
            {
                a: nn.Sequential(
                    nn.Linear(2 * f + 1, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU(), nn.Linear(hidden, 1)
                )
                for a, f in n_features.items()
            }
        )

    def forward(self, agent: str, cont: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        return self.mlp[agent](self.norm[agent](pooled(cont, mask))).squeeze(-1)
