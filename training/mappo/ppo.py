"""The PPO arithmetic the coordination trainer uses, each piece small enough to test by hand.

* :func:`masked_log_probs` (the heads' own, :mod:`olsf.training.imitation.network`) and
  :func:`masked_entropy`: a head's distribution over its valid rows; masked rows get a
  finite floor (never -inf), so log-probabilities, entropies and their gradients stay
  finite, and a masked row gets no gradient;
* :class:`ValueNormaliser`: running mean and deviation of the value targets; the critic
  learns normalised values, GAE sees them de-normalised;
* :func:`gae`: generalised advantage estimation over one decision sequence;
* :func:`normalise_per_agent`: advantages standardised within each agent's own samples
  (the stages' decisions differ in number and in scale of effect);
* :func:`policy_loss` and :func:`value_loss`: the clipped surrogate (with approx-KL and
  clip fraction) and the clipped value loss.
"""

from __future__ import annotations

import numpy as np
import torch


def masked_entropy(logp: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Entropy over the valid rows (a masked row's ``p log p`` is 0, not ``0 * -inf``)."""
    p = logp.exp()
    return -torch.where(mask, p * logp, torch.zeros_like(logp)).sum(-1)


class ValueNormaliser:
    """Running mean and variance of the value targets (Welford over batches)."""

    def __init__(self, eps: float = 1e-4):
        self.mean, self.var, self.count = 0.0, 1.0, eps

    def update(self, x: np.ndarray) -> None:
        x = np.asarray(x, dtype=np.float64)
        if not x.size:
            return
        b_mean, b_var, b_count = float(x.mean()), float(x.var()), x.size
        delta, total = b_mean - self.mean, self.count + b_count
        self.mean += delta * b_count / total
        m2 = self.var * self.count + b_var * b_count + delta**2 * self.count * b_count / total
        self.var, self.count = m2 / total, total

    @property
    def std(self) -> float:
        return float(np.sqrt(max(self.var, 1e-8)))

    def normalise(self, x):
        return (x - self.mean) / self.std

    def denormalise(self, x):
        return x * self.std + self.mean

    def state_dict(self) -> dict:
        return {"mean": self.mean, "var": self.var, "count": self.count}

    def load_state_dict(self, d: dict) -> None:
        self.mean, self.var, self.count = d["mean"], d["var"], d["count"]


def gae(
    rewards: np.ndarray, values: np.ndarray, last_value: float, dones: np.ndarray, gamma: float, lam: float
) -> tuple[np.ndarray, np.ndarray]:
    """(advantages, returns) of one sequence. ``values`` de-normalised; ``dones[t]`` True
    where the episode ends after step ``t`` (no bootstrap from ``last_value`` there)."""
    n = len(rewards)
    adv = np.zeros(n, dtype=np.float64)
    running = 0.0
    for t in range(n - 1, -1, -1):
        next_value = last_value if t == n - 1 else values[t + 1]
        alive = 0.0 if dones[t] else 1.0
        delta = rewards[t] + gamma * next_value * alive - values[t]
        running = delta + gamma * lam * alive * running
        adv[t] = running
    return adv, adv + values


def normalise_per_agent(adv: np.ndarray, agents: np.ndarray) -> np.ndarray:
    """Advantages standardised within each agent's samples."""
    out = np.zeros_like(adv, dtype=np.float64)
    for a in np.unique(agents):
        sel = agents == a
        part = adv[sel]
        out[sel] = (part - part.mean()) / (part.std() + 1e-8) if sel.sum() > 1 else 0.0
    return out


def policy_loss(
    new_logp: torch.Tensor, old_logp: torch.Tensor, adv: torch.Tensor, clip: float
) -> dict[str, torch.Tensor]:
    """Per-sample clipped surrogate, and the diagnostics (approx-KL, clip fraction)."""
    log_ratio = new_logp - old_logp
    ratio = log_ratio.exp()
    loss = -torch.min(ratio * adv, ratio.clamp(1 - clip, 1 + clip) * adv)
    with torch.no_grad():
        approx_kl = ((ratio - 1) - log_ratio).mean()  # the low-variance estimator (Schulman)
        clip_fraction = ((ratio - 1).abs() > clip).float().mean()
    return {"loss": loss, "approx_kl": approx_kl, "clip_fraction": clip_fraction}


def value_loss(value: torch.Tensor, old_value: torch.Tensor, target: torch.Tensor, clip: float) -> torch.Tensor:
    """Per-sample clipped value loss (values and targets normalised)."""
    clipped = old_value + (value - old_value).clamp(-clip, clip)
    return 0.5 * torch.max((value - target) ** 2, (clipped - target) ** 2)
