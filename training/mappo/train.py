"""``olsf train mappo|ippo``: the stage heads fine-tuned together by PPO on the env.

Reads top to bottom, as CleanRL's ``ppo.py`` does:

1. the actors: the four stage heads, warm-started from the imitation-learned models in the
   store (:mod:`.actors`); a frozen copy of them is the imitation policy that a decaying KL
   term keeps the actors near;
2. the critic: MAPPO, one centralized critic on the env's global state with a GRU across
   the episode's decisions (:class:`.critics.CentralCritic`); IPPO, one local critic per
   agent on its own observation (:class:`.critics.LocalCritics`); either behind the one
   :class:`.values.Critic` protocol, chosen when it is built, so the loop has no branch per
   trainer;
3. every iteration: episodes on training instances (seeds of ``seeds.COORDINATION``, never an
   evaluation or validation seed; the instance sets of the curriculum's current step),
   collected in parallel (:mod:`.rollout`, a process pool or Ray);
4. values, GAE on de-normalised values, per-agent advantage normalisation;
5. PPO epochs: the clipped surrogate on every sample (decisions with more than one valid
   row only), its stored mask re-applied; the clipped value loss; entropy; the KL term to
   the imitation policy; an early stop at ``target_kl``; the first ``critic_warmup``
   iterations train the critic alone;
6. now and then, greedy episodes on the validation instances, scored against C-SGH's tote
   moves on the same instances; the best actors so far are kept;
7. checkpoint (``--resume`` goes on from it), learning curves (CSV, PNG), and at the end the
   best actors exported to ONNX into the model store under the trainer's channel.

Reward: the env's, at reservation time: minus the tote moves a decision commits, so an
episode's rewards sum to ``-z_final``; no shaped terms (``docs/coordination.md``).
"""

from __future__ import annotations

import copy
import csv
import json
import platform
import subprocess
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch
from tqdm import tqdm

from olsf.features.observation import pad_rows
from olsf.policies.csgh_params import tuned_on
from olsf.policies.learned import model_store
from olsf.policies.registry import make_policy
from olsf.simulator import instances, profiles
from olsf.simulator.domain import System
from olsf.simulator.seeds import COORDINATION, VALIDATION
from olsf.simulator.simulation import Simulation
from olsf.stages.spec import STAGE_NAMES, check_subset
from olsf.training.env import WarehouseEnv
from olsf.training.imitation.export import onnx_bytes
from olsf.training.imitation.network import PolicyHead
from olsf.training.mappo import ppo
from olsf.training.mappo.actors import load_actors
from olsf.training.mappo.rollout import Episode, Job, actor_weights, collect
from olsf.training.mappo.values import Critic, make_critic

if TYPE_CHECKING:
    from concurrent.futures import Executor

TRAINERS = ("mappo", "ippo")


@dataclass(frozen=True)
class CoordinationConfig:
    trainer: str
    """mappo | ippo"""
    system: System
    """robot system"""
    profile: str = "default"
    """order profile of the training and validation instances (``family``: one member of the profile family per
    seed; never the held-out corner); the reference is the C-SGH tuned on it (``csgh-family`` for the family)"""
    channel: str | None = None
    """model-store channel the best actors are exported to (default: the trainer's name, the channel its policy
    serves; another name is served as ``mappo@NAME``)"""
    stages: tuple[str, ...] = ("order", "tote", "hold")
    """the agents trained, comma list of the stages; the others decide as C-SGH does (the robot stage's default is
    C-SGH's matching: its imitation head costs 8-17% on hai, docs/results/history.md "Which head does what")"""
    curriculum: tuple[str, ...] = field(default=("L-1,L-2", "L-1..L-4", "L-1..L-6"), metadata={"sep": ";"})
    """instance sets per curriculum step, ';' between steps, each an equal share of the iterations (keep to L-10
    and below: L-11..L-15 are scored only)"""
    iterations: int = 30
    """PPO iterations"""
    episodes: int = 8
    """episodes per iteration"""
    epochs: int = 4
    """PPO epochs per iteration"""
    minibatch: int = 256
    """samples per PPO minibatch"""
    lr_actor: float = 3e-5
    """actors' learning rate (warm-started actors: small steps)"""
    lr_critic: float = 1e-3
    """critic's learning rate"""
    gamma: float = 0.999
    """discount per decision"""
    lam: float = 0.95
    """GAE lambda"""
    clip: float = 0.1
    """PPO's clip of the probability ratio"""
    value_clip: float = 0.2
    """clip of the value loss"""
    entropy: float = 1e-3
    """entropy bonus weight"""
    kl_imitation: float = 0.1
    """weight of the KL term to the imitation policy at the start, decaying linearly to 0"""
    target_kl: float = 0.02
    """no more actor epochs in an iteration once the approximate KL of its last minibatches passes 1.5x this"""
    critic_warmup: int = 2
    """first iterations that train the critic alone (frozen actors)"""
    chunk: int = 64
    """truncated BPTT length of the central critic"""
    val_sets: str = "L-1..L-6"
    """validation sets"""
    val_seeds: int = 2
    """validation seeds per set, from the validation range's first (simulator/seeds.py)"""
    eval_every: int = 5
    """validate every N iterations"""
    seed: int = 0
    """seed: sampling, shuffling, instance draws"""
    workers: int = 2
    """rollout worker processes"""
    ray_address: str | None = None
    """run rollouts on this Ray cluster ('local': start one here)"""
    max_minutes: float = 60.0
    """wall-clock budget"""
    store: str = str(model_store.DEFAULT_STORE)
    """model store to warm-start from and export to"""

    def __post_init__(self):
        if self.trainer not in TRAINERS:
            raise ValueError(f"trainer must be one of {', '.join(TRAINERS)}, not {self.trainer!r}")
        for name in ("iterations", "episodes", "epochs", "minibatch", "chunk", "val_seeds", "eval_every", "workers"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1")
        object.__setattr__(self, "stages", check_subset(self.stages))  # in pipeline order
        profiles.check_trainable(self.profile)
        if self.channel is not None:
            model_store.check_channel(self.channel)
        for sets in (*self.curriculum, self.val_sets):
            instances.expand_names(sets)  # an unknown set fails here, before any work


def run_name(cfg: CoordinationConfig) -> str:
    """``mappo`` for all four agents, ``mappo-order-tote-hold`` for a subset, ``...-family`` on
    another profile than ``default``: run folders and versions."""
    agents = () if cfg.stages == STAGE_NAMES else cfg.stages
    profile = () if cfg.profile == "default" else (cfg.profile.replace(":", "-"),)
    return "-".join((cfg.trainer, *agents, *profile))


# ---------------------------------------------------------------- rollouts in parallel


class Pool:
    """``map(collect, jobs)`` on local worker processes, or on Ray when an address is given."""

    def __init__(self, workers: int, ray_address: str | None):
        self.ray = None
        self.pool: Executor | None = None
        if ray_address is not None:
            import ray

            ray.init(
                address=None if ray_address == "local" else ray_address,
                num_cpus=workers if ray_address == "local" else None,
                include_dashboard=False,
                log_to_driver=False,
            )
            self.ray, self.remote = ray, ray.remote(collect)
        elif workers > 1:
            from concurrent.futures import ProcessPoolExecutor
            from multiprocessing import get_context

            self.pool = ProcessPoolExecutor(workers, mp_context=get_context("spawn"))

    def map(self, jobs: list[Job]) -> list[Episode]:
        if self.ray is not None:
            return self.ray.get([self.remote.remote(job) for job in jobs])
        if self.pool is None:
            return [collect(job) for job in jobs]
        return list(self.pool.map(collect, jobs))

    def close(self) -> None:
        if self.ray is not None:
            self.ray.shutdown()
        elif self.pool is not None:
            self.pool.shutdown()


# ---------------------------------------------------------------- values


def explained_variance(pred: np.ndarray, target: np.ndarray) -> float:
    var = np.var(target)
    return float("nan") if var == 0 else float(1 - np.var(target - pred) / var)


# ---------------------------------------------------------------- validation


def validation_reference(cfg: CoordinationConfig, names: list[str], seeds: range) -> dict[tuple[str, int], int]:
    """The tote moves of the C-SGH tuned on the run's profile on each validation instance
    (the figure the actors are scored against)."""
    reference = tuned_on(cfg.profile)[0]
    return {
        (name, seed): Simulation(
            instances.generate(name, cfg.system, seed, profiles.member_for(cfg.profile, seed)),
            make_policy(reference, system=cfg.system),
            seed=seed,
        )
        .run()
        .z_final
        for name in names
        for seed in seeds
    }


def git_commit() -> str | None:
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True)
        return out.stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None


# ---------------------------------------------------------------- the trainer


@dataclass
class Learners:
    """What the trainer trains and checkpoints: the actors (and the frozen imitation policy
    the KL term keeps them near), the critic, their optimisers, the value normaliser."""

    actors: dict[str, PolicyHead]
    imitation: dict[str, PolicyHead]
    critic: Critic
    actor_opt: torch.optim.Optimizer
    critic_opt: torch.optim.Optimizer
    values_norm: ppo.ValueNormaliser

    def checkpoint(self) -> dict:
        return {
            "actors": {s: a.state_dict() for s, a in self.actors.items()},
            "critic": self.critic.module.state_dict(),
            "actor_opt": self.actor_opt.state_dict(),
            "critic_opt": self.critic_opt.state_dict(),
            "values_norm": self.values_norm.state_dict(),
        }

    def restore(self, saved: dict, stages: tuple[str, ...]) -> None:
        for s in stages:
            self.actors[s].load_state_dict(saved["actors"][s])
        self.critic.module.load_state_dict(saved["critic"])
        self.actor_opt.load_state_dict(saved["actor_opt"])
        self.critic_opt.load_state_dict(saved["critic_opt"])
        self.values_norm.load_state_dict(saved["values_norm"])

    def kept(self, iteration: int, score: float) -> dict:
        """The actors as they are now, as the best so far."""
        return {
            "iteration": iteration,
            "val_ratio_to_csgh": score,
            "actors": {s: copy.deepcopy(a.state_dict()) for s, a in self.actors.items()},
        }


@dataclass(frozen=True)
class Batch:
    """One iteration's samples, flat, with their advantages and value targets."""

    agents: np.ndarray
    cont: list[np.ndarray]
    kind: list[np.ndarray]
    mask: list[np.ndarray]
    action: torch.Tensor
    old_logp: torch.Tensor
    advantages: torch.Tensor
    old_values: np.ndarray  # de-normalised
    targets_n: np.ndarray
    old_values_n: np.ndarray


def run_sets(cfg: CoordinationConfig) -> list[str]:
    """Every instance set the run trains or validates on, sorted."""
    return sorted(
        {n for sets in cfg.curriculum for n in instances.expand_names(sets)} | set(instances.expand_names(cfg.val_sets))
    )


def padding(cfg: CoordinationConfig) -> tuple[int, int]:
    """Stations and robots the global state is padded to: the most of any set of the run."""
    sets_all = run_sets(cfg)
    return max(instances.SIZES[n].stations for n in sets_all), max(instances.SIZES[n].robots for n in sets_all)


def build_learners(cfg: CoordinationConfig, max_stations: int, max_robots: int) -> Learners:
    """1. the actors, warm-started, and the imitation policy, frozen; 2. the critic."""
    actors = load_actors(cfg.store, cfg.system, cfg.stages)
    imitation = {s: copy.deepcopy(a).eval() for s, a in actors.items()}
    for head in imitation.values():
        head.requires_grad_(False)
    actor_opt = torch.optim.Adam([p for a in actors.values() for p in a.parameters()], lr=cfg.lr_actor, eps=1e-5)
    probe = WarehouseEnv(run_sets(cfg)[0], cfg.system, max_stations=max_stations, max_robots=max_robots)
    critic = make_critic(
        cfg.trainer,
        state_size=probe.state_space.shape[0],
        chunk=cfg.chunk,
        minibatch=cfg.minibatch,
        value_clip=cfg.value_clip,
    )
    critic_opt = torch.optim.Adam(critic.module.parameters(), lr=cfg.lr_critic, eps=1e-5)
    return Learners(actors, imitation, critic, actor_opt, critic_opt, ppo.ValueNormaliser())


def rollouts(
    cfg: CoordinationConfig,
    it: int,
    names: list[str],
    learners: Learners,
    pool: Pool,
    rng: np.random.Generator,
    sizes: tuple[int, int],
) -> list[Episode]:
    """3. episodes on the curriculum step's sets, training seeds only (empty ones dropped)."""
    weights = actor_weights(learners.actors)
    jobs = [
        Job(
            weights,
            cfg.system,
            names[int(rng.integers(len(names)))],
            COORDINATION.start + it * cfg.episodes + e,
            int(rng.integers(2**31)),
            max_stations=sizes[0],
            max_robots=sizes[1],
            profile=cfg.profile,
        )
        for e in range(cfg.episodes)
    ]
    return [ep for ep in pool.map(jobs) if len(ep)]


def advantages(cfg: CoordinationConfig, learners: Learners, episodes: list[Episode]) -> Batch:
    """4. values, GAE on de-normalised values, per-agent advantage normalisation."""
    values_norm = learners.values_norm
    adv_all, ret_all, old_v_all = [], [], []
    for ep, v_norm in zip(episodes, learners.critic.values(episodes)):
        v = values_norm.denormalise(v_norm)
        adv, ret = ppo.gae(np.array(ep.reward), v, 0.0, np.eye(len(ep))[-1].astype(bool), cfg.gamma, cfg.lam)
        adv_all.append(adv)
        ret_all.append(ret)
        old_v_all.append(v)
    returns = np.concatenate(ret_all)
    old_values = np.concatenate(old_v_all)
    values_norm.update(returns)
    agents = np.concatenate([np.array(ep.agent) for ep in episodes])
    return Batch(
        agents=agents,
        cont=[c for ep in episodes for c in ep.cont],
        kind=[k for ep in episodes for k in ep.kind],
        mask=[m for ep in episodes for m in ep.mask],
        action=torch.tensor([a for ep in episodes for a in ep.action]),
        old_logp=torch.tensor([p for ep in episodes for p in ep.logp], dtype=torch.float32),
        advantages=torch.tensor(ppo.normalise_per_agent(np.concatenate(adv_all), agents), dtype=torch.float32),
        old_values=old_values,
        targets_n=values_norm.normalise(returns),
        old_values_n=values_norm.normalise(old_values),
    )


def ppo_epochs(
    cfg: CoordinationConfig,
    learners: Learners,
    episodes: list[Episode],
    batch: Batch,
    it: int,
    rng: np.random.Generator,
) -> dict[str, list[float]]:
    """5. PPO epochs: the critic's value losses, then (after the warm-up) the actors' clipped
    surrogate with entropy and the KL term, until the target-KL early stop."""
    kl_weight = cfg.kl_imitation * max(0.0, 1.0 - it / max(cfg.iterations - 1, 1))
    train_actors = it >= cfg.critic_warmup
    stats: dict[str, list[float]] = {k: [] for k in ("approx_kl", "clip_fraction", "value_loss", "kl_imitation")}
    stats.update({f"entropy_{s}": [] for s in STAGE_NAMES})
    critic = learners.critic
    stopped = False
    for _epoch in range(cfg.epochs):
        critic.module.train()
        for value_loss in critic.losses(episodes, batch.targets_n, batch.old_values_n, rng):
            learners.critic_opt.zero_grad()
            value_loss.backward()
            torch.nn.utils.clip_grad_norm_(critic.module.parameters(), 0.5)
            learners.critic_opt.step()
            stats["value_loss"].append(float(value_loss.detach()))
        if not train_actors or stopped:
            continue
        for stage in cfg.stages:  # minibatches within one agent (one head per batch)
            idx = np.flatnonzero(batch.agents == STAGE_NAMES.index(stage))
            rng.shuffle(idx)
            for start in range(0, len(idx), cfg.minibatch):
                actor_step(cfg, learners, batch, stage, idx[start : start + cfg.minibatch], kl_weight, stats)
        if stats["approx_kl"] and np.mean(stats["approx_kl"][-4:]) > 1.5 * cfg.target_kl:
            stopped = True  # target-KL early stop: no more actor epochs this iteration
    return stats


def actor_step(
    cfg: CoordinationConfig,
    learners: Learners,
    batch: Batch,
    stage: str,
    mb: np.ndarray,
    kl_weight: float,
    stats: dict[str, list[float]],
) -> None:
    """One minibatch of one agent: the clipped surrogate, entropy and the KL term to the imitation policy."""
    c_rows, k_rows, m_rows = pad_rows(
        [batch.cont[i] for i in mb], [batch.kind[i] for i in mb], [batch.mask[i] for i in mb]
    )
    c, k, m = torch.from_numpy(c_rows), torch.from_numpy(k_rows), torch.from_numpy(m_rows)
    actor = learners.actors[stage]
    logp_all = actor(c, k, m)
    new_logp = logp_all.gather(1, batch.action[mb][:, None]).squeeze(1)
    losses = ppo.policy_loss(new_logp, batch.old_logp[mb], batch.advantages[mb], cfg.clip)
    entropy = ppo.masked_entropy(logp_all, m)
    with torch.no_grad():
        il_logp = learners.imitation[stage](c, k, m)
    kl_il = torch.where(m, logp_all.exp() * (logp_all - il_logp), torch.zeros_like(logp_all)).sum(-1)
    loss = losses["loss"].mean() - cfg.entropy * entropy.mean() + kl_weight * kl_il.mean()
    learners.actor_opt.zero_grad()
    loss.backward()
    torch.nn.utils.clip_grad_norm_(actor.parameters(), 0.5)
    learners.actor_opt.step()
    stats["approx_kl"].append(float(losses["approx_kl"]))
    stats["clip_fraction"].append(float(losses["clip_fraction"]))
    stats["kl_imitation"].append(float(kl_il.mean().detach()))
    stats[f"entropy_{stage}"].append(float(entropy.mean().detach()))


def iteration_row(
    it: int,
    minutes: float,
    sets: str,
    episodes: list[Episode],
    batch: Batch,
    stats: dict[str, list[float]],
    values_norm: ppo.ValueNormaliser,
) -> dict:
    """The iteration's line of the curves (validation filled in when it runs)."""
    return {
        "iteration": it,
        "minutes": minutes,
        "sets": sets,
        "episodes": len(episodes),
        "samples": len(batch.action),
        "train_z_mean": float(np.mean([ep.z_final for ep in episodes])),
        "return_mean": float(np.mean([sum(ep.reward) for ep in episodes])),
        "value_loss": _mean(stats["value_loss"]),
        "explained_variance": explained_variance(values_norm.normalise(batch.old_values), batch.targets_n),
        "approx_kl": _mean(stats["approx_kl"]),
        "clip_fraction": _mean(stats["clip_fraction"]),
        "kl_imitation": _mean(stats["kl_imitation"]),
        **{f"entropy_{s}": _mean(stats[f"entropy_{s}"]) for s in STAGE_NAMES},
        "val_ratio_to_csgh": float("nan"),
    }


def train(
    cfg: CoordinationConfig,
    *,
    out: str | Path = "runs/coordination",
    resume: bool = False,
    progress: bool = True,
    command: str = "",
) -> dict:
    started = time.perf_counter()
    torch.manual_seed(cfg.seed)
    torch.set_num_threads(1)
    rng = np.random.default_rng(cfg.seed)
    folder = Path(out) / cfg.system / f"{run_name(cfg)}-seed{cfg.seed}"
    folder.mkdir(parents=True, exist_ok=True)
    sizes = padding(cfg)
    learners = build_learners(cfg, *sizes)  # 1. actors, 2. critic

    history: list[dict] = []
    best: dict | None = None
    first_iteration = 0
    ckpt = folder / "checkpoint.pt"
    saved = torch.load(ckpt, weights_only=False) if resume and ckpt.exists() else None
    if saved is not None:
        learners.restore(saved, cfg.stages)
        history, best, first_iteration = saved["history"], saved["best"], saved["iteration"] + 1
        rng = np.random.default_rng(cfg.seed + first_iteration)
    # the run's minutes go on across resumes (curves, manifest); the budget is this process's
    clock = started - 60 * (history[-1]["minutes"] if history else 0.0)

    reference = validation_reference(cfg, instances.expand_names(cfg.val_sets), VALIDATION.take(cfg.val_seeds))
    pool = Pool(cfg.workers, cfg.ray_address)
    warm_start = validate(pool, learners.actors, cfg, reference, *sizes) if first_iteration == 0 else None
    if warm_start is None and saved is not None:
        warm_start = saved.get("warm_start")
    if best is None and warm_start is not None:  # training must beat the warm start to replace it
        best = learners.kept(-1, warm_start)
    bar = tqdm(
        range(first_iteration, cfg.iterations),
        desc=f"{cfg.trainer} {cfg.system}",
        disable=not progress,
        initial=first_iteration,
        total=cfg.iterations,
    )
    try:
        for it in bar:
            step = min(it * len(cfg.curriculum) // cfg.iterations, len(cfg.curriculum) - 1)
            episodes = rollouts(cfg, it, instances.expand_names(cfg.curriculum[step]), learners, pool, rng, sizes)
            batch = advantages(cfg, learners, episodes)
            stats = ppo_epochs(cfg, learners, episodes, batch, it, rng)
            # 6. validation now and then (greedy), the best actors kept
            minutes = round((time.perf_counter() - clock) / 60, 2)
            row = iteration_row(it, minutes, cfg.curriculum[step], episodes, batch, stats, learners.values_norm)
            if it % cfg.eval_every == cfg.eval_every - 1 or it == cfg.iterations - 1:
                row["val_ratio_to_csgh"] = validate(pool, learners.actors, cfg, reference, *sizes)
                if best is None or row["val_ratio_to_csgh"] < best["val_ratio_to_csgh"]:
                    best = learners.kept(it, row["val_ratio_to_csgh"])
                bar.set_postfix(val_vs_csgh=f"{row['val_ratio_to_csgh']:.4f}")
            history.append(row)
            # 7. checkpoint and curves
            state = {"history": history, "best": best, "iteration": it, "config": asdict(cfg), "warm_start": warm_start}
            torch.save({**learners.checkpoint(), **state}, ckpt)
            write_curves(history, folder)
            if (time.perf_counter() - started) / 60 > cfg.max_minutes:
                break  # the wall-clock budget: export what is best so far
    finally:
        pool.close()

    if best is None:  # no validation ran yet: score the actors as they are
        best = {
            "iteration": history[-1]["iteration"],
            "val_ratio_to_csgh": validate(Pool(1, None), learners.actors, cfg, reference, *sizes),
            "actors": {s: a.state_dict() for s, a in learners.actors.items()},
        }
    return export(cfg, best, history, folder, command, clock, warm_start)


def validate(pool: Pool, actors, cfg: CoordinationConfig, reference: dict, max_stations: int, max_robots: int) -> float:
    """Summed tote moves of greedy episodes on the validation instances over C-SGH's; inf
    if any episode did not finish (a stalled warehouse has made fewer moves, not better ones)."""
    weights = actor_weights(actors)
    jobs = [
        Job(
            weights,
            cfg.system,
            name,
            seed,
            0,
            greedy=True,
            max_stations=max_stations,
            max_robots=max_robots,
            profile=cfg.profile,
        )
        for name, seed in reference
    ]
    episodes = pool.map(jobs)
    if not all(ep.finished for ep in episodes):
        return float("inf")
    return sum(ep.z_final for ep in episodes) / sum(reference.values())


def _mean(values: list[float]) -> float:
    return float(np.mean(values)) if values else float("nan")


def write_curves(history: list[dict], folder: Path) -> None:
    with open(folder / "curves.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(history[0]))
        writer.writeheader()
        writer.writerows(history)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    its = [h["iteration"] for h in history]
    panels = [
        ("validation tote moves / C-SGH", ["val_ratio_to_csgh"]),
        ("mean return (= -tote moves)", ["return_mean"]),
        ("entropy per agent", [f"entropy_{s}" for s in STAGE_NAMES]),
        ("approx KL, clip fraction", ["approx_kl", "clip_fraction"]),
        ("value loss", ["value_loss"]),
        ("explained variance", ["explained_variance"]),
    ]
    fig, axes = plt.subplots(2, 3, figsize=(14, 7))
    for ax, (title, keys) in zip(axes.ravel(), panels):
        for key in keys:
            ys = [h[key] for h in history]
            pts = [(x, y) for x, y in zip(its, ys) if y == y]  # NaN: not measured that iteration
            if pts:
                ax.plot(*zip(*pts), marker="o" if key == "val_ratio_to_csgh" else None, label=key)
        ax.set_title(title)
        ax.set_xlabel("iteration")
        if len(keys) > 1 and ax.lines:
            ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(folder / "curves.png", dpi=90)
    plt.close(fig)


def export(
    cfg: CoordinationConfig,
    best: dict,
    history: list[dict],
    folder: Path,
    command: str,
    started: float,
    warm_start: float | None = None,
) -> dict:
    """The best actors to ONNX, as new versions in the store under the trainer's channel."""
    actors = load_actors(cfg.store, cfg.system, cfg.stages)
    minutes = round((time.perf_counter() - started) / 60, 2)
    channel = cfg.channel or cfg.trainer
    written = {}
    for stage, head in actors.items():
        head.load_state_dict(best["actors"][stage])
        manifest = {
            "trainer": cfg.trainer,
            "command": command,
            "commit": git_commit(),
            "config": asdict(cfg),
            "k": model_store.load(cfg.store, cfg.system, stage)[1]["k"],
            "model": head.config,
            "warm_start": model_store.current_version(cfg.store, cfg.system, stage),
            "seeds": {
                "training_from": COORDINATION.start,
                "validation": [VALIDATION.start, VALIDATION.start + cfg.val_seeds - 1],
                "trainer": cfg.seed,
            },
            "iterations": len(history),
            "best_iteration": best["iteration"],
            "val_ratio_to_csgh": best["val_ratio_to_csgh"],
            "val_ratio_to_csgh_warm_start": warm_start,
            "profile": cfg.profile,
            "reference": tuned_on(cfg.profile)[0],
            "train_minutes": minutes,
            "machine": f"{platform.machine()}, {__import__('os').cpu_count()} cores",
        }
        version = f"{run_name(cfg)}-{cfg.seed}"
        written[stage] = str(
            model_store.save(cfg.store, cfg.system, stage, onnx_bytes(head.eval()), manifest, version, channel=channel)
        )
    for stage in set(STAGE_NAMES) - set(cfg.stages):  # the policy serves C-SGH's chooser there
        model_store.unpoint(cfg.store, cfg.system, stage, channel)
    (folder / "result.json").write_text(
        json.dumps(
            {
                "best_iteration": best["iteration"],
                "val_ratio_to_csgh": best["val_ratio_to_csgh"],
                "val_ratio_to_csgh_warm_start": warm_start,
                "minutes": minutes,
                "models": written,
            },
            indent=2,
        )
        + "\n"
    )
    return {
        "best_iteration": best["iteration"],
        "val_ratio_to_csgh": best["val_ratio_to_csgh"],
        "val_ratio_to_csgh_warm_start": warm_start,
        "minutes": minutes,
        "models": written,
        "iterations": len(history),
        "folder": str(folder),
    }
