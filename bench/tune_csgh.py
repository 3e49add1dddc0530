"""Tune every C-SGH parameter for one robot system, on training seeds only.

    python bench/tune_csgh.py --system hai [--passes 1] [--seeds 2] [--check-seeds 3] [--workers 1]

Coordinate search from the current defaults (``CSGHParams()``, the ``csgh-v1`` preset):
for each parameter in turn, its candidate values (``CANDIDATES``, some relative to the
value it has now) are scored with the others fixed, and the best replaces the incumbent
if it lowers the score by more than ``--min-gain``; ``--passes`` rounds over all the
parameters. A point's score is the mean of ``z_final / lb_z`` over the instance sets
L-2..L-14 and ``--seeds`` training seeds from 10000 (``seeds.TUNING``). The winner and the
defaults are then scored on ``--check-seeds`` further training seeds (10000 + seeds
onwards), which the search never used. Benchmarks report evaluation seeds 0-4
(:mod:`olsf.simulator.seeds` lists every range).
``alpha`` stays 1: the matching and the fill step depend on ``beta / alpha`` only.

(A random search with local refinement, one seed a point, was tried first: its winner
was worse than the defaults on unseen seeds, noise chosen as signal; docs/baselines.md.)

Writes ``search.csv`` (every point scored) and ``best.json`` (the winner, its check
against the defaults, the command) to ``--out/<system>/``.
"""

from __future__ import annotations

import argparse
import csv
import json
import shlex
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path

from tqdm import tqdm

from olsf.policies.compose import csgh
from olsf.policies.csgh_params import CANDIDATES, TUNED, CSGHParams
from olsf.simulator.instances import expand_names, generate
from olsf.simulator.profiles import check_trainable, member_for
from olsf.simulator.seeds import TUNING
from olsf.simulator.simulation import Simulation, Stall

TRAIN_SETS = expand_names("L-2..L-14")


@dataclass(frozen=True)
class Args:
    system: str = "hai"
    """robot system to tune for: hai or exotec"""
    passes: int = 1
    """rounds over all parameters"""
    seeds: int = 2
    """training seeds per point during the search"""
    check_seeds: int = 3
    """further training seeds for the final check against the defaults"""
    min_gain: float = 0.001
    """score decrease a change must bring to be taken"""
    workers: int = 1
    """parallel processes"""
    out: str = "runs/tune_csgh"
    """output folder"""
    profile: str = "default"
    """order profile of the instances; family: one member of the profile family per seed"""
    start: str = "v1"
    """the search's starting point: v1 (CSGHParams(), as the shipped tuning ran) or tuned (the system's TUNED)"""


#: the score of an episode that stalls: far above any that finishes, so the point is never taken
STALLED = 100.0


def episode(job: tuple[CSGHParams, str, str, int, str]) -> float:
    params, name, system, seed, profile = job
    try:
        summary = Simulation(generate(name, system, seed, member_for(profile, seed)), csgh(params), seed=seed).run()
    except Stall:
        return STALLED
    return summary.z_final / summary.lb_z


def score(pool, points: list[CSGHParams], system: str, seeds: list[int], bar, profile: str) -> list[float]:
    """Mean z_final / lb_z of each point over TRAIN_SETS x seeds; the largest sets go first."""
    jobs = [(i, (p, n, system, s, profile)) for i, p in enumerate(points) for n in reversed(TRAIN_SETS) for s in seeds]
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
    try:
        check_trainable(args.profile)
    except ValueError as exc:
        parser.error(f"--profile: {exc}")
    if args.start not in ("v1", "tuned"):
        parser.error(f"--start must be v1 or tuned, not {args.start!r}")
    started = time.perf_counter()
    search_seeds = list(TUNING.take(args.seeds))
    check_seeds = list(TUNING.take(args.check_seeds, offset=args.seeds))
    defaults = TUNED[args.system] if args.start == "tuned" else CSGHParams()
    rows: list[dict] = []
    with ProcessPoolExecutor(args.workers) as pool, tqdm(desc=f"tune {args.system}", unit="ep") as bar:
        [best_score] = score(pool, [defaults], args.system, search_seeds, bar, args.profile)
        best = defaults
        rows.append({"pass": 0, "changed": "", **asdict(best), "score": best_score, "taken": True})
        for n in range(1, args.passes + 1):
            for name, values in CANDIDATES.items():
                current = getattr(best, name)
                points = [replace(best, **{name: v}) for v in values(current) if v != current]
                bar.total = (bar.total or 0) + len(points) * len(TRAIN_SETS) * len(search_seeds)
                scores = score(pool, points, args.system, search_seeds, bar, args.profile)
                top = min(range(len(points)), key=lambda i: scores[i]) if points else None
                for i, (p, s) in enumerate(zip(points, scores)):
                    taken = i == top and s < best_score - args.min_gain
                    rows.append({"pass": n, "changed": name, **asdict(p), "score": s, "taken": taken})
                if top is not None and scores[top] < best_score - args.min_gain:
                    best, best_score = points[top], scores[top]
        check = score(pool, [defaults, best], args.system, check_seeds, bar, args.profile)
    out = Path(args.out) / args.system
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "search.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    result = {
        "system": args.system,
        "params": asdict(best),
        "search_score": round(best_score, 5),
        "default_search_score": round(rows[0]["score"], 5),
        "check_score": round(check[1], 5),
        "default_check_score": round(check[0], 5),
        "train_sets": TRAIN_SETS,
        "profile": args.profile,
        "search_seeds": search_seeds,
        "check_seeds": check_seeds,
        "command": "python bench/tune_csgh.py " + " ".join(shlex.quote(a) for a in sys.argv[1:]),
        "minutes": round((time.perf_counter() - started) / 60, 1),
    }
    (out / "best.json").write_text(json.dumps(result, indent=2) + "\n")
    changed = {k: v for k, v in asdict(best).items() if v != getattr(defaults, k)}
    print(f"changed from the defaults: {changed}")
    print(f"search seeds {search_seeds}: {rows[0]['score']:.4f} -> {best_score:.4f}")
    print(f"check seeds {check_seeds}: defaults {check[0]:.4f}, winner {check[1]:.4f}")
    print(f"written to {out}/ (best.json, search.csv)")


if __name__ == "__main__":
    main()
