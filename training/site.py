"""``olsf train site``: a site's own model from its order history.

Reads top to bottom, one phase a progress bar:

1. **Split.** The history's orders in arrival order; the last ``holdout_share`` (a fifth)
   is kept out of everything below and only evaluated on. Too short a history to split
   is a :class:`SiteHistoryError` (the CLI's exit 2).
2. **Fit a site generator** on the rest (:class:`SiteGenerator`): baskets resampled whole
   (a basket is an order's lines and priority), arrivals at the history's rate for each
   quarter hour of the day, the share of orders present at the start as in the history; the
   site's stock, stations and fleet as they are.
3. **Adapt the generalist order head**: static instances drawn from the generator, solved
   exactly (CP-SAT, the order stage), imitated starting from the ``current`` head
   (``olsf train imitate``'s trainer, warm-started; its feature scaling kept).
4. **Tune C-SGH on the site**: the coordinate search of ``bench/tune_csgh.py`` (one pass
   over ``CANDIDATES`` from the shipped tuned setting) on shifts drawn from the generator.
5. **Write the channel** ``NAME`` into the model store: the adapted order head with a
   manifest of all of the above (``site``: history, split, generator, tuning), the site's
   C-SGH setting in it; the tote, hold and robot stages point at their ``current`` heads.
   ``bq-order@NAME`` is the adapted head on the site's C-SGH setting, ``csgh@NAME`` the
   site-tuned C-SGH alone.
6. **Evaluate** on the held-out part: C-SGH (shipped and site-tuned), the generalist
   ``bq-order`` and ``bq-order@NAME``, each on ``replicates`` copies of the held-out orders
   that differ in the robots' start points, paired by copy against the site-tuned C-SGH:
   the mean ratio of tote moves with its 95% t-interval and the wins. The verdict table is
   printed and written beside the run (``verdict.md``, ``verdict.json``).

Every draw takes its seed from ``SiteConfig.seed``; the same history and seed give the same
channel byte for byte.
"""

from __future__ import annotations

import gzip
import json
import math
import re
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from olsf.policies.compose import csgh
from olsf.policies.csgh_params import CANDIDATES, TUNED, CSGHParams
from olsf.policies.learned import model_store
from olsf.policies.registry import PolicyOptions, make_policy
from olsf.simulator.domain import Instance, Order
from olsf.simulator.instances import robots_on_floor
from olsf.simulator.metrics import paired_ratios
from olsf.simulator.seeds import TRAINING, VALIDATION
from olsf.simulator.simulation import Simulation, Stall
from olsf.training.expert import expert_records
from olsf.training.imitation.train import TrainConfig
from olsf.training.imitation.train import train as imitate

MIN_FIT_ORDERS, MIN_HELD_ORDERS = 20, 5
STALLED = 100.0  # a tuning episode that stalls scores far above any that finishes


class SiteHistoryError(ValueError):
    """A history the workflow cannot use (too short to split); the message says why."""


@dataclass(frozen=True)
class SiteConfig:
    name: str
    """the channel the site's model is written to (bq-order@NAME)"""
    holdout_share: float = 0.2
    """the last share of the history's orders, kept out for evaluation only"""
    expert_instances: int = 90
    """static site instances solved exactly for the order head (a third as many more for validation)"""
    expert_time_limit_s: float = 1.0
    """CP-SAT seconds per static instance"""
    proven_only: bool = True
    """adapt on the instances CP-SAT proved optimal only (its incumbents teach worse: docs/heads.md)"""
    epochs: int = 8
    """imitation epochs from the generalist"""
    lr: float = 3e-4
    """peak learning rate of the adaptation (the generalist was trained at 1e-3)"""
    tune_shifts: int = 3
    """generated shifts that score each C-SGH setting"""
    replicates: int = 5
    """copies of the held-out part (robots' start points drawn anew) that the evaluation pairs over (2 or more)"""
    seed: int = 0
    """seed of every draw and of the training"""
    threads: int = 1
    """torch threads"""


# ------------------------------------------------------------------ 1. split


def split_history(instance: Instance, share: float) -> tuple[Instance, Instance]:
    """(fit part, held-out part) of the orders in arrival order; the held-out part's clock
    starts at its first order."""
    if not 0 < share < 1:
        raise SiteHistoryError(f"--holdout-share must be between 0 and 1, not {share}")
    orders = sorted(instance.orders, key=lambda o: (o.arrival_s, o.id))
    n_held = round(len(orders) * share)
    fit, held = orders[: len(orders) - n_held], orders[len(orders) - n_held :]
    if len(fit) < MIN_FIT_ORDERS or len(held) < MIN_HELD_ORDERS:
        raise SiteHistoryError(
            f"the history has {len(orders)} orders: splitting off its last {share:.0%} leaves {len(fit)} to learn "
            f"from and {len(held)} to evaluate on; at least {MIN_FIT_ORDERS} and {MIN_HELD_ORDERS} are needed "
            f"(at least {math.ceil(max(MIN_FIT_ORDERS / (1 - share), MIN_HELD_ORDERS / share))} orders)"
        )
    start = held[0].arrival_s
    held = [replace(o, arrival_s=round(o.arrival_s - start, 3)) for o in held]
    return replace(instance, orders=tuple(fit)), replace(instance, name=f"{instance.name}-held-out", orders=tuple(held))


# ------------------------------------------------------------------ 2. the site generator


BUCKET_S = 900.0  # arrival rates are estimated for each quarter hour of the day
BUCKETS_PER_DAY = 96


class SiteGenerator:
    """Orders like the fit part's: baskets resampled whole, arrivals at the history's rate
    for each quarter hour of the day (the day's clock starting at the history's first
    order), over the time the history covers that quarter hour."""

    def __init__(self, fit: Instance):
        self.site = fit
        self.baskets = [(o.lines, o.priority) for o in fit.orders]
        arrivals = np.array([o.arrival_s for o in fit.orders])
        self.start_share = float(np.mean(arrivals == 0))
        later = arrivals[arrivals > 0]
        counts = np.zeros(BUCKETS_PER_DAY)
        seen_s = np.zeros(BUCKETS_PER_DAY)  # how long the history watched each quarter hour
        if len(later):
            np.add.at(counts, (later // BUCKET_S).astype(int) % BUCKETS_PER_DAY, 1)
            end = float(later.max())
            for b in range(int(end // BUCKET_S) + 1):
                seen_s[b % BUCKETS_PER_DAY] += min(BUCKET_S, end - b * BUCKET_S)
        self.rate_per_s = np.divide(counts, seen_s, out=np.zeros(BUCKETS_PER_DAY), where=seen_s > 0)

    def describe(self) -> dict:
        return {
            "baskets": len(self.baskets),
            "orders_at_start_share": round(self.start_share, 4),
            "orders_per_hour_by_quarter_hour": [round(float(r) * 3600, 2) for r in self.rate_per_s],
        }

    def _orders(self, rng: np.random.Generator, n: int, arrivals: np.ndarray) -> tuple[Order, ...]:
        picks = rng.integers(0, len(self.baskets), size=n)
        return tuple(
            Order(f"G{i:05d}", round(float(t), 3), self.baskets[k][1], self.baskets[k][0])
            for i, (k, t) in enumerate(zip(picks, arrivals))
        )

    def static(self, rng: np.random.Generator, name: str) -> Instance:
        """A small instance of the site, every order at t = 0 (what the exact order stage solves)."""
        n_stations = len(self.site.layout.stations)  # two to four of them (all of a smaller site)
        stations = self.site.layout.stations[: int(rng.integers(min(2, n_stations), min(4, n_stations) + 1))]
        slots = sum(s.slots for s in stations)
        n = int(rng.integers(max(2, slots), 3 * slots + 1))
        layout = replace(self.site.layout, stations=stations)
        return replace(self.site, name=name, layout=layout, orders=self._orders(rng, n, np.zeros(n)))

    def shift(self, rng: np.random.Generator, n: int, name: str) -> Instance:
        """``n`` orders arriving as the history's do (quarter hour by quarter hour from its start)."""
        times: list[float] = [0.0] * round(n * self.start_share)
        b = 0
        while len(times) < n and self.rate_per_s.sum() > 0:
            k = int(rng.poisson(self.rate_per_s[b % BUCKETS_PER_DAY] * BUCKET_S))
            times += sorted(float(t) for t in b * BUCKET_S + rng.uniform(0, BUCKET_S, size=k))
            b += 1
        times = (times + [0.0] * n)[:n]
        return replace(self.site, name=name, orders=self._orders(rng, n, np.array(times)))


# ------------------------------------------------------------------ 3. adapt the order head


def write_expert_data(gen: SiteGenerator, cfg: SiteConfig, folder: Path, time_limit_s: float) -> dict:
    """Exact order-stage solutions of static site instances, in ``olsf expert``'s layout."""
    system = gen.site.system
    root = folder / system / "order"
    root.mkdir(parents=True, exist_ok=True)
    n_val = max(1, cfg.expert_instances // 3)
    jobs = [("train", seed) for seed in TRAINING.take(cfg.expert_instances)]
    jobs += [("val", seed) for seed in VALIDATION.take(n_val)]
    counts = {"train": 0, "val": 0}
    proven = {"train": 0, "val": 0}  # what --proven-only keeps for training
    with gzip.open(root / "train.jsonl.gz", "wt") as tr, gzip.open(root / "val.jsonl.gz", "wt") as va:
        for split, seed in tqdm(jobs, desc="site experts", unit="inst"):
            inst = gen.static(np.random.default_rng([cfg.seed, seed]), f"{gen.site.name}-static")
            for rec in expert_records(replace(inst, seed=seed), ("order",), time_limit_s, split=split):
                (tr if split == "train" else va).write(json.dumps(rec, separators=(",", ":")) + "\n")
                counts[split] += 1
                proven[split] += rec["status"] == "OPTIMAL"
    manifest: dict[str, object] = {
        "format": "olsf-expert/1",
        "system": system,
        "site": gen.site.name,
        "stages": ["order"],
    }
    manifest |= {"records": counts, "proven": proven, "time_limit_s": time_limit_s, "seed": cfg.seed}
    (folder / system / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
    return manifest


# ------------------------------------------------------------------ 4. tune C-SGH on the site


def _score(params: CSGHParams, shifts: list[Instance]) -> float:
    """Mean z_final / lb_z of C-SGH on ``params`` over ``shifts``."""
    total = 0.0
    for inst in shifts:
        try:
            summary = Simulation(inst, csgh(params), seed=inst.seed).run()
        except Stall:
            total += STALLED
            continue
        total += summary.z_final / summary.lb_z
    return total / len(shifts)


def tune_csgh(shifts: list[Instance], start: CSGHParams, min_gain: float = 0.001) -> tuple[CSGHParams, list[dict]]:
    """One pass of the coordinate search over ``CANDIDATES`` (``bench/tune_csgh.py``'s moves)."""
    best, best_score = start, _score(start, shifts)
    rows = [{"changed": "", "score": round(best_score, 5)}]
    bar = tqdm(CANDIDATES.items(), desc="tune csgh", unit="param")
    for name, values in bar:
        current = getattr(best, name)
        for v in values(current):
            if v == current:
                continue
            point = replace(best, **{name: v})
            s = _score(point, shifts)
            rows.append({"changed": f"{name}={v}", "score": round(s, 5)})
            if s < best_score - min_gain:
                best, best_score = point, s
        bar.set_postfix(score=f"{best_score:.4f}")
    return best, rows


# ------------------------------------------------------------------ 6. evaluate


def replicate(held: Instance, r: int) -> Instance:
    """Copy ``r`` of the held-out part: the same orders and stock, robots' start points drawn from ``r``."""
    layout = held.layout
    robots = robots_on_floor(len(held.robots), layout.bays, layout.aisles, np.random.default_rng([r, 7_002]))
    return replace(held, seed=r, robots=robots)


def paired(z: dict[str, list[int]], against: str) -> dict[str, dict]:
    """Per policy: its tote moves, copy by copy against ``against``'s (``paired_ratios``:
    the mean ratio with its 95% t-interval, and the wins)."""
    rows = [
        {"instance": "held-out", "system": "site", "seed": r, "policy": policy, "z_final": moves}
        for policy, per_copy in z.items()
        for r, moves in enumerate(per_copy)
    ]
    out = {}
    for policy, moves in z.items():
        c = paired_ratios(rows, "site", policy, against)
        assert c is not None  # every policy ran every copy
        out[policy] = {
            "tote_moves": sum(moves),
            "ratio": round(c["mean_ratio"], 4),
            "ci95": [round(c["ci95"][0], 4), round(c["ci95"][1], 4)],
            "wins": c["wins"],
            "copies": c["runs"],
        }
    return out


def thin_training(verdict: dict, proven_only: bool) -> str | None:
    """A warning when few of the static site instances were proven optimal, so that the order
    head was adapted on little (``--proven-only`` trains on those alone); None otherwise."""
    expert = verdict["expert"]
    n, kept = expert["records"]["train"], expert["proven"]["train"]
    if not proven_only or kept * 3 >= n:
        return None
    return (
        f"warning: only {kept} of {n} static site instances were proven optimal within "
        f"{expert['time_limit_s']:g} s, so the order head was adapted on "
        f"{verdict['training']['samples']['train']} samples; a longer --expert-time-limit-s, more "
        "--expert-instances or --no-proven-only gives it more to learn from"
    )


def verdict_table(rows: dict[str, dict], against: str) -> str:
    lines = [
        f"| policy | tote moves (all copies) | / {against}, per copy [95% CI] | fewer moves than {against} |",
        "|---|---|---|---|",
    ]
    for policy, r in rows.items():
        lo, hi = r["ci95"]
        lines.append(
            f"| {policy} | {r['tote_moves']} | {r['ratio']:.4f} [{lo:.4f}, {hi:.4f}] | {r['wins']} / {r['copies']} |"
        )
    return "\n".join(lines)


# ------------------------------------------------------------------ the workflow


def train_site(
    instance: Instance,
    cfg: SiteConfig,
    *,
    store: str | Path = model_store.DEFAULT_STORE,
    out: str | Path = "runs/site",
    command: str = "",
    source: dict | None = None,
) -> dict:
    """The whole workflow (module docstring); returns the verdict and writes the channel."""
    model_store.check_channel(cfg.name)
    if cfg.replicates < 2:
        raise SiteHistoryError("--replicates must be at least 2: the interval pairs copies of the held-out part")
    pointer = model_store.stage_dir(store, instance.system, "order") / cfg.name
    taken_by_other = (
        pointer.is_file() and "site" not in model_store.load(store, instance.system, "order", channel=cfg.name)[1]
    )
    if cfg.name in model_store.CHANNELS or taken_by_other:
        raise SiteHistoryError(
            f"--name {cfg.name!r} is a channel of the store's own models; name the site's model otherwise"
        )
    system = instance.system
    folder = Path(out) / cfg.name
    folder.mkdir(parents=True, exist_ok=True)

    fit, held = split_history(instance, cfg.holdout_share)
    gen = SiteGenerator(fit)

    expert = write_expert_data(gen, cfg, folder / "expert", cfg.expert_time_limit_s)

    shifts = [
        gen.shift(np.random.default_rng([cfg.seed, 9_000 + i]), len(fit.orders), f"{instance.name}-tune-{i}")
        for i in range(cfg.tune_shifts)
    ]
    params, search = tune_csgh(shifts, TUNED[system])

    # this channel's versions only (a channel "site-b" has pointer "site-b" and versions "site-b-N")
    mine = re.compile(rf"{re.escape(cfg.name)}-(\d+)")
    folder_names = (p.name for p in model_store.stage_dir(store, system, "order").glob("*") if p.is_dir())
    taken = [int(m.group(1)) for m in map(mine.fullmatch, folder_names) if m]
    version = f"{cfg.name}-{max(taken, default=0) + 1}"
    site = {
        "name": cfg.name,
        "source": source or {"instance": instance.name},
        "orders": {"history": len(instance.orders), "fit": len(fit.orders), "held_out": len(held.orders)},
        "config": asdict(cfg),
        "generator": gen.describe(),
        "expert": expert,
        "csgh_params": asdict(params),
        "csgh_tuning": {"shifts": cfg.tune_shifts, "start": "the shipped tuned setting", "search": search},
    }
    train_cfg = TrainConfig(
        stage="order",
        system=system,
        data=str(folder / "expert"),
        epochs=cfg.epochs,
        lr=cfg.lr,
        seed=cfg.seed,
        threads=cfg.threads,
        init_channel="current",
        proven_only=cfg.proven_only,
    )
    try:
        trained = imitate(
            train_cfg,
            store=store,
            checkpoints=folder / "checkpoints",
            version=version,
            command=command,
            channel=cfg.name,
            extra={"site": site},
        )
    except ValueError as exc:  # no samples left (none proven optimal): say so, name the way out
        way_out = "more --expert-instances, a longer --expert-time-limit-s, or --no-proven-only"
        raise SiteHistoryError(f"{exc}; {way_out}") from None
    for stage in ("tote", "hold", "robot"):  # bq@NAME: the shipped heads on the other stages
        current = model_store.current_version(store, system, stage)
        (model_store.stage_dir(store, system, stage) / cfg.name).write_text(current + "\n")

    policies = ["csgh", f"csgh@{cfg.name}", "bq-order", f"bq-order@{cfg.name}"]
    z: dict[str, list[int]] = {p: [] for p in policies}
    options = PolicyOptions(model_store=store)
    jobs = [(p, r) for r in range(cfg.replicates) for p in policies]
    for policy, r in tqdm(jobs, desc="evaluate held-out", unit="run"):
        inst = replicate(held, r)
        z[policy].append(Simulation(inst, make_policy(policy, options, system=system), seed=r).run().z_final)
    against = f"csgh@{cfg.name}"
    rows = paired(z, against)
    verdict = {
        "channel": cfg.name,
        "system": system,
        "version": version,
        "held_out_orders": len(held.orders),
        "against": against,
        "rows": rows,
        "training": {k: trained[k] for k in ("best_epoch", "epochs_run", "samples", "metrics")},
        "expert": {k: expert[k] for k in ("records", "proven", "time_limit_s")},
        "command": command,
    }
    manifest_path = Path(trained["folder"]) / "manifest.json"  # the channel's manifest holds the verdict too
    manifest = json.loads(manifest_path.read_text())
    manifest["site"]["verdict"] = {k: verdict[k] for k in ("held_out_orders", "against", "rows")}
    manifest_path.write_text(json.dumps(manifest, indent=2) + "\n")
    (folder / "verdict.json").write_text(json.dumps(verdict, indent=2) + "\n")
    (folder / "verdict.md").write_text(verdict_table(rows, against) + "\n")
    return verdict
