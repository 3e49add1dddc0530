"""Score C-SGH settings on the same training seeds, the way bench/tune_csgh.py scores a point.

    python bench/compare_csgh.py --system hai --seeds 10002,10003,10004 \
        [--settings csgh-v1,csgh,docs/results/tune_csgh/hai-random-best.json] [--workers 2]

A setting is a preset name (``csgh-v1``, ``csgh``) or a ``best.json`` that bench/tune_csgh.py
wrote. Prints, per setting, the mean ``z_final / lb_z`` and the total tote moves over
L-2..L-14 and the seeds.
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from olsf.policies.compose import csgh
from olsf.policies.csgh_params import TUNED, V1, CSGHParams
from olsf.simulator.instances import expand_names, generate
from olsf.simulator.simulation import Simulation

SETS = expand_names("L-2..L-14")


def setting(spec: str, system: str) -> CSGHParams:
    if spec == "csgh-v1":
        return V1
    if spec == "csgh":
        return TUNED[system]
    path = Path(spec)
    if not path.is_file():
        raise SystemExit(f"--settings: {spec!r} is neither csgh, csgh-v1 nor a best.json file")
    return CSGHParams(**json.loads(path.read_text())["params"])


def episode(job: tuple[CSGHParams, str, str, int]) -> tuple[int, float]:
    params, name, system, seed = job
    summary = Simulation(generate(name, system, seed), csgh(params), seed=seed).run()
    return summary.z_final, summary.z_final / summary.lb_z


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--system", choices=("hai", "exotec"), required=True)
    parser.add_argument("--seeds", default="10002,10003,10004")
    parser.add_argument("--settings", default="csgh-v1,csgh")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    specs = args.settings.split(",")
    points = [setting(s, args.system) for s in specs]
    jobs = [(p, n, args.system, seed) for p in points for n in SETS for seed in seeds]
    with ProcessPoolExecutor(args.workers) as pool:
        results = list(pool.map(episode, jobs))
    per = len(SETS) * len(seeds)
    print(f"{args.system}, L-2..L-14, seeds {seeds}:")
    for i, spec in enumerate(specs):
        part = results[i * per : (i + 1) * per]
        print(f"  {spec}: mean z/lb {sum(r for _, r in part) / per:.4f}, tote moves {sum(z for z, _ in part)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
