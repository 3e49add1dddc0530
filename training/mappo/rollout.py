"""Rollouts: whole episodes of the env (the epoch pipeline) with the actors choosing rows.

:func:`collect` runs one episode and returns its samples; it is a plain function of plain
data (the actors' weights as numpy arrays, the instance, the seeds), so the trainer maps
it over a local process pool (``--workers``) or a Ray cluster (``--ray-address``) alike.

A sample is a decision with more than one valid row: its observation (rows, kinds, mask:
the mask is stored with it and re-applied when log-probabilities are recomputed), the row
chosen, its log-probability, the env's global state and the simulated seconds since the
previous sample (the critic's inputs), and the reward: the tote moves committed from this
decision until the next sample, negated. Decisions with one valid row are taken without a
sample; their rewards go to the sample before them. The rewards of an episode sum to
``-z_final``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from olsf.policies.csgh_params import tuned_on
from olsf.simulator.domain import System
from olsf.stages.spec import STAGE_NAMES
from olsf.training.env import WarehouseEnv
from olsf.training.imitation.network import PolicyHead


@dataclass
class Episode:
    instance: str
    seed: int
    agent: list[int] = field(default_factory=list)  # index into STAGE_NAMES
    cont: list[np.ndarray] = field(default_factory=list)
    kind: list[np.ndarray] = field(default_factory=list)
    mask: list[np.ndarray] = field(default_factory=list)
    action: list[int] = field(default_factory=list)
    logp: list[float] = field(default_factory=list)
    reward: list[float] = field(default_factory=list)
    state: list[np.ndarray] = field(default_factory=list)
    dt: list[float] = field(default_factory=list)
    z_final: int = 0
    finished: bool = False
    forced: int = 0

    def __len__(self) -> int:
        return len(self.action)


@dataclass(frozen=True)
class Job:
    """One episode to run: the actors' weights, where, and how to choose."""

    weights: dict  # stage -> {"config": ..., "state": {name: np.ndarray}}; stages without one decide as C-SGH
    system: System
    instance: str
    seed: int  # the instance's seed (and the simulator's)
    sample_seed: int  # the actors' sampling
    greedy: bool = False
    max_stations: int | None = None
    max_robots: int | None = None
    profile: str = "default"  # the order profile the instance is drawn from (family: the seed's member)


def actor_weights(actors: dict[str, PolicyHead]) -> dict:
    return {
        s: {"config": a.config, "state": {k: v.detach().cpu().numpy() for k, v in a.state_dict().items()}}
        for s, a in actors.items()
    }


def actors_from(weights: dict) -> dict[str, PolicyHead]:
    actors = {}
    for stage, w in weights.items():
        head = PolicyHead(**w["config"])
        head.load_state_dict({k: torch.from_numpy(np.array(v)) for k, v in w["state"].items()})
        actors[stage] = head.eval()
    return actors


def collect(job: Job) -> Episode:
    torch.set_num_threads(1)
    actors = actors_from(job.weights)
    env = WarehouseEnv(
        job.instance,
        job.system,
        profile=job.profile,
        params=tuned_on(job.profile)[1],  # the stages no actor plays: the C-SGH tuned on the same data
        max_stations=job.max_stations,
        max_robots=job.max_robots,
        agents=tuple(actors),
    )
    env.reset(seed=job.seed)
    gen = torch.Generator().manual_seed(job.sample_seed)
    ep = Episode(job.instance, job.seed)
    pending, last_time = 0.0, env.simulation.state.now
    while env.ask is not None:
        stage = env.ask.stage
        obs = env.asked_observation
        valid = np.flatnonzero(obs.mask)
        if len(valid) == 1:
            action = int(valid[0])
            ep.forced += 1
        else:
            with torch.no_grad():
                logp = actors[stage](
                    torch.from_numpy(obs.cont[None]), torch.from_numpy(obs.kind[None]), torch.from_numpy(obs.mask[None])
                )[0]
            if job.greedy:
                action = int(torch.argmax(logp))
            else:
                action = int(torch.multinomial(logp.exp(), 1, generator=gen))
            now = env.simulation.state.now
            ep.agent.append(STAGE_NAMES.index(stage))
            ep.cont.append(obs.cont)
            ep.kind.append(obs.kind)
            ep.mask.append(obs.mask)
            ep.action.append(action)
            ep.logp.append(float(logp[action]))
            ep.state.append(env.state())
            ep.dt.append(now - last_time)
            ep.reward.append(pending)  # what came before the first sample
            pending, last_time = 0.0, now
        env.step(action)
        r = float(env.rewards[stage])
        if ep.reward:
            ep.reward[-1] += r
        else:
            pending += r
    ep.z_final = env.z
    ep.finished = env.simulation.state.finished
    return ep
