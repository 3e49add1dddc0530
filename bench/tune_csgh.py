"""Tune every C-SGH parameter for one robot system, on training seeds only.

    python bench/tune_csgh.py --system hai [--random 60] [--local 40] [--top 5] [--seed 0] [--workers 2]

The search, in the unit cube of the parameters below (``SPACE``), seeded:

1. the current defaults and ``--random`` uniform samples;
2. ``--local`` samples around the best so far, in batches of ``--workers``, the step
   shrinking as the search goes on (a simple (1+lambda) evolution strategy);
3. the ``--top`` best re-scored on two more training seeds; the winner is the best mean.

A point's score is the mean of ``z_final / lb_z`` over the instance sets L-2..L-14, one
episode each, on training seed 10000 (stages 1-2) and 10000-10002 (stage 3). Benchmarks
report seeds 0-4 and imitation uses 10000+ for S sets only, so no reported episode was
seen here. ``alpha`` stays 1: the matching and the fill step depend on ``beta / alpha`` only.

Writes ``samples.csv`` (every point, its stage and score) and ``best.json`` (the winner,
the command, the seeds) to ``--out/<system>/``; docs/baselines.md records the run.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import shlex
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np
from tqdm import tqdm

from olsf.policies.csgh import csgh
from olsf.policies.csgh_params import CSGHParams
from olsf.simulator.instances import expand_names, generate
from olsf.simulator.simulation import Simulation

TRAIN_SETS = expand_names("L-2..L-14")
SEED_BASE = 10_000

#: parameter -> (kind, low, high); kind "lin", "log", "int" (log-spaced integers), "choice"
SPACE: dict[str, tuple[str, float, float]] = {
    "beta": ("log", 0.5, 32.0),
    "window": ("int", 4, 1000),
    "pool_weight": ("lin", 0.0, 2.0),
    "transfer_bonus": ("lin", 0.0, 4.0),
    "return_utility": ("lin", 0.0, 3.0),
    "age_scale_s": ("log", 60.0, 7200.0),
    "priority_weight": ("lin", 0.0, 2.0),
    "prefer_large": ("choice", 0, 1),
    "hold_reserve": ("choice", 0, 4),
    "hold_share": ("lin", 0.0, 0.3),
}


@dataclass(frozen=True)
class Args:
    system: str = "hai"
    """robot system to tune for: hai or exotec"""
    random: int = 60
    """uniform samples in stage 1"""
    local: int = 40
    """samples around the best in stage 2"""
    top: int = 5
    """points re-scored on more seeds in stage 3"""
    seed: int = 0
    """seed of the search itself"""
    workers: int = 2
    """parallel processes"""
    out: str = "runs/tune_csgh"
    """output folder"""


def decode(u: np.ndarray) -> dict[str, float]:
    """A point of the unit cube -> C-SGH parameters."""
    params = {}
    for x, (name, (kind, low, high)) in zip(np.clip(u, 0.0, 1.0), SPACE.items()):
        if kind == "lin":
            value = low + x * (high - low)
        elif kind == "log":
            value = math.exp(math.log(low) + x * (math.log(high) - math.log(low)))
        elif kind == "int":
            value = float(round(math.exp(math.log(low) + x * (math.log(high) - math.log(low)))))
        else:
            value = float(min(int(low + x * (high - low + 1)), int(high)))
        params[name] = round(value, 4)
    return params


def encode(params: CSGHParams) -> np.ndarray:
    """C-SGH parameters -> the unit cube (the inverse of ``decode``, up to rounding)."""
    u = []
    for name, (kind, low, high) in SPACE.items():
        v = getattr(params, name)
        if kind == "lin":
            u.append((v - low) / (high - low))
        elif kind in ("log", "int"):
            u.append((math.log(min(max(v, low), high)) - math.log(low)) / (math.log(high) - math.log(low)))
        else:
            u.append((v - low + 0.5) / (high - low + 1))
    return np.clip(np.array(u), 0.0, 1.0)


def episode(job: tuple[dict, str, str, int]) -> float:
    params, name, system, seed = job
    summary = Simulation(generate(name, system, seed), csgh(CSGHParams(**params)), seed=seed).run()
    return summary["z_final"] / summary["lb_z"]


def score(pool: ProcessPoolExecutor, points: list[dict], system: str, seeds: list[int], bar: tqdm) -> list[float]:
    """Mean z_final / lb_z of each point over TRAIN_SETS x seeds; the largest sets go first."""
    jobs = [(i, (p, n, system, s)) for i, p in enumerate(points) for n in reversed(TRAIN_SETS) for s in seeds]
    totals = [0.0] * len(points)
    for (i, _), ratio in zip(jobs, pool.map(episode, [job for _, job in jobs], chunksize=1)):
        totals[i] += ratio
        bar.update()
    return [t / (len(TRAIN_SETS) * len(seeds)) for t in totals]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    for f in fields(Args):
        parser.add_argument("--" + f.name.replace("_", "-"), type=type(f.default), default=f.default)
    args = Args(**vars(parser.parse_args()))
    if args.system not in ("hai", "exotec"):
        parser.error(f"--system must be hai or exotec, not {args.system!r}")
    rng = np.random.default_rng(args.seed)
    started = time.perf_counter()
    defaults = asdict(CSGHParams())
    base = {k: v for k, v in defaults.items() if k in SPACE}
    rows: list[dict] = []
    total = (1 + args.random + args.local) * len(TRAIN_SETS) + (args.top + 1) * 2 * len(TRAIN_SETS)
    with ProcessPoolExecutor(args.workers) as pool, tqdm(total=total, desc=f"tune {args.system}", unit="ep") as bar:
        # stage 1: the defaults and uniform samples
        cube = [encode(CSGHParams())] + [rng.random(len(SPACE)) for _ in range(args.random)]
        points = [base] + [decode(u) for u in cube[1:]]
        for p, u, s in zip(points, cube, score(pool, points, args.system, [SEED_BASE], bar)):
            rows.append({"stage": "default" if p is base else "random", **p, "score": s, "_u": u})
        # stage 2: around the best so far, the step shrinking from 0.15 to 0.03 of the range
        done = 0
        while done < args.local:
            best = min(rows, key=lambda r: r["score"])
            step = 0.15 - 0.12 * done / max(args.local, 1)
            batch = [np.clip(best["_u"] + rng.normal(0.0, step, len(SPACE)), 0, 1) for _ in range(args.workers)]
            batch = batch[: args.local - done]
            points = [decode(u) for u in batch]
            for p, u, s in zip(points, batch, score(pool, points, args.system, [SEED_BASE], bar)):
                rows.append({"stage": "local", **p, "score": s, "_u": u})
            done += len(batch)
        # stage 3: the best few on two more seeds; their score becomes the 3-seed mean
        ranked = sorted(rows, key=lambda r: r["score"])[: args.top]
        if rows[0] not in ranked:  # the defaults too, so that the winner is measured against them alike
            ranked.append(rows[0])
        points = [{k: r[k] for k in SPACE} for r in ranked]
        more = score(pool, points, args.system, [SEED_BASE + 1, SEED_BASE + 2], bar)
        for r, s in zip(ranked, more):
            r["score_3_seeds"] = (r["score"] + 2 * s) / 3
    winner = min(ranked, key=lambda r: r["score_3_seeds"])
    out = Path(args.out) / args.system
    out.mkdir(parents=True, exist_ok=True)
    columns = ["stage", *SPACE, "score", "score_3_seeds"]
    with open(out / "samples.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=columns, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    result = {
        "system": args.system,
        "params": {**defaults, **{k: winner[k] for k in SPACE}},
        "score_3_seeds": round(winner["score_3_seeds"], 5),
        "default_score_3_seeds": round(rows[0]["score_3_seeds"], 5),
        "train_sets": TRAIN_SETS,
        "seeds": [SEED_BASE, SEED_BASE + 1, SEED_BASE + 2],
        "command": "python bench/tune_csgh.py " + " ".join(shlex.quote(a) for a in sys.argv[1:]),
        "minutes": round((time.perf_counter() - started) / 60, 1),
    }
    (out / "best.json").write_text(json.dumps(result, indent=2) + "\n")
    print(f"the top {args.top} and the defaults (stage 'default') on 3 seeds:")
    for r in sorted(ranked, key=lambda r: r["score_3_seeds"]):
        print(f"  {r['score_3_seeds']:.4f}  {r['stage']:<8} " + ", ".join(f"{k}={r[k]:g}" for k in SPACE))
    print(f"winner and samples in {out}/ (best.json, samples.csv)")


if __name__ == "__main__":
    main()
