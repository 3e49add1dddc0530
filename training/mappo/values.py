"""The critic's side of the coordination trainer: one :class:`Critic` protocol, MAPPO's and IPPO's implementations.

The trainer (:func:`olsf.training.mappo.train.train`) only asks a critic for each episode's
values and for its value losses; which critic it is was chosen once, when it was built
(:func:`make_critic`), so the trainer's loop has no branch per trainer:

* :class:`Central` (MAPPO): :class:`~.critics.CentralCritic` on the env's global state with a
  GRU across the episode; its values remember the GRU's hidden state before every sample, so
  that the losses run truncated BPTT on chunks from there;
* :class:`Local` (IPPO): :class:`~.critics.LocalCritics`, one per agent on its own
  observation; its losses are minibatches within one agent.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Protocol, cast

import numpy as np
import torch

from olsf.features.observation import pad_rows
from olsf.features.spec import STAGE_FEATURES
from olsf.stages.spec import STAGE_NAMES
from olsf.training.mappo import ppo
from olsf.training.mappo.critics import CentralCritic, LocalCritics, RunningNorm, pooled
from olsf.training.mappo.rollout import Episode


class Critic(Protocol):
    @property
    def module(self) -> torch.nn.Module:
        """The network the critic's optimiser trains and the checkpoint saves."""
        ...

    def values(self, episodes: list[Episode]) -> list[np.ndarray]:
        """Each episode's normalised values, the input statistics updated from it first (in
        episode order); remembers what :meth:`losses` needs of this iteration."""
        ...

    def losses(
        self, episodes: list[Episode], targets_n: np.ndarray, old_values_n: np.ndarray, rng: np.random.Generator
    ) -> Iterator[torch.Tensor]:
        """Minibatch value losses over the iteration's samples (flat, episode after episode)."""
        ...


def stack_states(ep: Episode) -> tuple[torch.Tensor, torch.Tensor]:
    return torch.from_numpy(np.stack(ep.state)), torch.tensor(ep.dt, dtype=torch.float32) / 60.0


class Central:
    """MAPPO's centralized critic (module docstring)."""

    def __init__(self, state_size: int, chunk: int, minibatch: int, value_clip: float):
        self.module = CentralCritic(state_size)
        self.chunk, self.minibatch, self.value_clip = chunk, minibatch, value_clip
        self.hidden: list[torch.Tensor] = []  # per episode of the iteration: the GRU's state before each sample

    def values(self, episodes: list[Episode]) -> list[np.ndarray]:
        critic, out = self.module, []
        self.hidden = []
        for ep in episodes:
            critic.norm.update(critic.inputs(*stack_states(ep)))
            state, dt = stack_states(ep)
            with torch.no_grad():
                values, hidden = critic(state[None], dt[None], torch.zeros(1, critic.hidden))
            self.hidden.append(torch.cat([torch.zeros(1, critic.hidden), hidden[0, :-1]]))
            out.append(values[0].numpy())
        return out

    def losses(
        self, episodes: list[Episode], targets_n: np.ndarray, old_values_n: np.ndarray, rng: np.random.Generator
    ) -> Iterator[torch.Tensor]:
        """Truncated BPTT on chunks of ``chunk`` samples from their stored hidden states."""
        offsets = np.cumsum([0] + [len(ep) for ep in episodes])
        chunks = [(e, s) for e, ep in enumerate(episodes) for s in range(0, len(ep), self.chunk)]
        rng.shuffle(chunks)
        per_batch = max(1, self.minibatch // self.chunk)
        for start in range(0, len(chunks), per_batch):
            loss: torch.Tensor | float = 0.0
            count = 0
            for e, s in chunks[start : start + per_batch]:
                ep = episodes[e]
                state, dt = stack_states(ep)
                sl = slice(s, min(s + self.chunk, len(ep)))
                values, _ = self.module(state[None, sl], dt[None, sl], self.hidden[e][s][None])
                g = slice(offsets[e] + sl.start, offsets[e] + sl.stop)
                old, target = (torch.tensor(x[g], dtype=torch.float32) for x in (old_values_n, targets_n))
                loss = loss + ppo.value_loss(values[0], old, target, self.value_clip).sum()
                count += sl.stop - sl.start
            assert isinstance(loss, torch.Tensor)  # a minibatch has at least one chunk
            yield loss / count


class Local:
    """IPPO's local critics, one per agent (module docstring)."""

    def __init__(self, minibatch: int, value_clip: float):
        self.module = LocalCritics({s: spec.n_features for s, spec in STAGE_FEATURES.items()})
        self.minibatch, self.value_clip = minibatch, value_clip

    def values(self, episodes: list[Episode]) -> list[np.ndarray]:
        critics, out = self.module, []
        for ep in episodes:
            rows = {stage: [i for i, g in enumerate(ep.agent) if g == a] for a, stage in enumerate(STAGE_NAMES)}
            for stage, idx in rows.items():
                if idx:
                    cont, _, mask = _padded(ep, idx)
                    cast(RunningNorm, critics.norm[stage]).update(
                        pooled(torch.from_numpy(cont), torch.from_numpy(mask))
                    )
            v = np.zeros(len(ep))
            with torch.no_grad():
                for stage, idx in rows.items():
                    if idx:
                        cont, _, mask = _padded(ep, idx)
                        v[idx] = critics(stage, torch.from_numpy(cont), torch.from_numpy(mask)).numpy()
            out.append(v)
        return out

    def losses(
        self, episodes: list[Episode], targets_n: np.ndarray, old_values_n: np.ndarray, rng: np.random.Generator
    ) -> Iterator[torch.Tensor]:
        """Minibatches within one agent, agent after agent."""
        cont = [c for ep in episodes for c in ep.cont]
        mask = [m for ep in episodes for m in ep.mask]
        agents = np.concatenate([np.array(ep.agent) for ep in episodes])
        for a, stage in enumerate(STAGE_NAMES):
            idx = np.flatnonzero(agents == a)
            rng.shuffle(idx)
            for start in range(0, len(idx), self.minibatch):
                mb = idx[start : start + self.minibatch]
                c_rows, _, m_rows = pad_rows(
                    [cont[i] for i in mb], [np.zeros(len(cont[i]), np.int64) for i in mb], [mask[i] for i in mb]
                )
                c, m = torch.from_numpy(c_rows), torch.from_numpy(m_rows)
                values = self.module(stage, c, m)
                old, target = (torch.tensor(x[mb], dtype=torch.float32) for x in (old_values_n, targets_n))
                yield ppo.value_loss(values, old, target, self.value_clip).mean()


def _padded(ep: Episode, idx: list[int]) -> tuple[np.ndarray, ...]:
    return pad_rows([ep.cont[i] for i in idx], [ep.kind[i] for i in idx], [ep.mask[i] for i in idx])


def make_critic(trainer: str, *, state_size: int, chunk: int, minibatch: int, value_clip: float) -> Critic:
    """MAPPO's central critic or IPPO's local ones: the one place that tells the trainers apart."""
    if trainer == "mappo":
        return Central(state_size, chunk, minibatch, value_clip)
    return Local(minibatch, value_clip)
