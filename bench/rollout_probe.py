"""How far below C-SGH can an online policy get here? The rollout probe against C-SGH.

    python bench/rollout_probe.py [--instances L-1..L-5] [--systems hai,exotec] [--seeds 1]
                                  [--samples 4] [--oracle] [--workers 2] [--out runs/rollout_probe]

Runs the lookahead probe (:mod:`olsf.training.rollout`) and C-SGH with the same parameters
on the same episodes (seeds from 0: held out from every tuning and training seed), writes
``results.csv`` and prints a table with the probe's tote moves against C-SGH's.
"""

from __future__ import annotations

import argparse
import csv
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from tqdm import tqdm

from olsf.policies.compose import csgh
from olsf.simulator.instances import expand_names, generate
from olsf.simulator.simulation import Simulation
from olsf.training.rollout import VARIANTS, run_probe


def job(args: tuple[str, str, int, int, bool]) -> dict:
    name, system, seed, samples, oracle = args
    instance = generate(name, system, seed)
    base = Simulation(instance, csgh(), seed=seed).run()
    probe = run_probe(instance, seed=seed, samples=samples, oracle=oracle)
    row = {"instance": name, "system": system, "seed": seed, "csgh": base.z_final, "probe": probe.summary.z_final}
    row.update(rollouts=probe.rollouts, runtime_s=round(probe.runtime_s, 1))
    row.update({f"chose_{k}": v for k, v in probe.chosen.items()})
    return row


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--instances", default="L-1..L-5")
    parser.add_argument("--systems", default="hai,exotec")
    parser.add_argument("--seeds", type=int, default=1)
    parser.add_argument("--samples", type=int, default=4, help="resampled futures per candidate (default 4)")
    parser.add_argument(
        "--oracle",
        action="store_true",
        help="roll forward on the true future (a diagnostic, not a policy); --samples 1",
    )
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default="runs/rollout_probe")
    args = parser.parse_args()
    samples = 1 if args.oracle else args.samples  # the true future is one future
    systems, names = args.systems.split(","), expand_names(args.instances)
    jobs = [(n, s, seed, samples, args.oracle) for s in systems for n in names for seed in range(args.seeds)]
    jobs.sort(key=lambda j: -int(j[0].split("-")[1]))  # the largest first
    with ProcessPoolExecutor(args.workers) as pool:
        rows = list(tqdm(pool.map(job, jobs), total=len(jobs), desc="probe", unit="ep"))
    rows.sort(key=lambda r: (r["system"], int(r["instance"].split("-")[1]), r["seed"]))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "results.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    print("| instance | system | seed | csgh | probe | probe / csgh | epochs switched | runtime s |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        switched = sum(r[f"chose_{k}"] for k in VARIANTS if k != "csgh")
        print(
            f"| {r['instance']} | {r['system']} | {r['seed']} | {r['csgh']} | {r['probe']} | "
            f"{r['probe'] / r['csgh']:.3f} | {switched} | {r['runtime_s']} |"
        )
    for system in args.systems.split(","):
        part = [r for r in rows if r["system"] == system]
        total = sum(r["probe"] for r in part) / sum(r["csgh"] for r in part)
        print(f"{system}: probe / csgh over all runs {total:.4f} ({len(part)} runs)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
