"""Grid search of C-SGH's weights on training seeds (never the seeds benchmarks report).

    python bench/tune_csgh.py [--seeds 2] [--seed-base 1000] [--workers 2] [--out runs/tune_csgh]

Scores every grid point by the mean of z_final / lb_z over the training episodes (both
systems, instance sets spread over the L range), makespan as the tie-break, and prints the
ranking; the winner becomes ``CSGHParams``' defaults (docs/baselines.md records the run).
"""

from __future__ import annotations

import argparse
import csv
import itertools
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from olsf.simulator.instances import generate
from olsf.policies.csgh import CSGHParams, CSGHPolicy
from olsf.simulator.simulation import Simulation

GRID = {
    "alpha": [0.25, 0.5, 1.0],
    "beta": [0.5, 1.0, 2.0, 4.0, 8.0],
    "window": [24, 1000],
    "prefer_large": [0.0, 1.0],
}
TRAIN_SETS = ["L-2", "L-6", "L-10", "L-14"]
SYSTEMS = ["hai", "exotec"]


@dataclass(frozen=True)
class Args:
    seeds: int = 2
    """training seeds per instance set and system"""
    seed_base: int = 1000
    """first training seed; benchmarks report seeds 0.. (below 1000)"""
    workers: int = 2
    """parallel processes"""
    out: str = "runs/tune_csgh"
    """output folder for grid.csv"""


def episode(job: tuple[dict, str, str, int]) -> tuple[str, float, float]:
    params, name, system, seed = job
    summary = Simulation(generate(name, system, seed), CSGHPolicy(CSGHParams(**params))).run()
    return repr(sorted(params.items())), summary["z_final"] / summary["lb_z"], summary["makespan_s"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    for name, default in vars(Args()).items():
        parser.add_argument("--" + name.replace("_", "-"), type=type(default), default=default)
    args = Args(**vars(parser.parse_args()))

    points = [dict(zip(GRID, values)) for values in itertools.product(*GRID.values())]
    seeds = range(args.seed_base, args.seed_base + args.seeds)
    jobs = [(p, n, s, seed) for p in points for n in TRAIN_SETS for s in SYSTEMS for seed in seeds]
    scores: dict[str, list[tuple[float, float]]] = {}
    with ProcessPoolExecutor(args.workers) as pool:
        for key, ratio, makespan in tqdm(pool.map(episode, jobs, chunksize=4), total=len(jobs), desc="grid"):
            scores.setdefault(key, []).append((ratio, makespan))

    rows = []
    for point in points:
        runs = scores[repr(sorted(point.items()))]
        rows.append({**point, "z_over_lb": sum(r for r, _ in runs) / len(runs), "makespan_s": sum(m for _, m in runs) / len(runs)})
    rows.sort(key=lambda r: (round(r["z_over_lb"], 4), r["makespan_s"]))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "grid.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    print(f"{len(jobs)} episodes; best first (mean z_final/lb_z over {TRAIN_SETS} x {SYSTEMS} x seeds {list(seeds)}):")
    for row in rows[:10]:
        print("  " + ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items()))
    print(f"grid written to {out / 'grid.csv'}")


if __name__ == "__main__":
    main()
