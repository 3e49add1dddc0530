"""Simulator speed: one L-15 episode under C-SGH per system, wall time and events per second.

    python bench/sim_speed.py [--instance L-15] [--policy csgh] [--repeat 3] [--profile]

Target (issue 2): an L-15 C-SGH episode in at most 20 s on a 2-core machine, both systems.
"""

from __future__ import annotations

import argparse
import cProfile
import platform
import pstats
import statistics
import time

from olsf.policies.registry import make_policy
from olsf.simulator.instances import generate
from olsf.simulator.simulation import Simulation


def episode(name: str, system: str, policy: str, seed: int) -> dict:
    instance = generate(name, system, seed)
    sim = Simulation(instance, make_policy(policy), seed=seed)
    t0 = time.perf_counter()
    summary = sim.run()
    wall = time.perf_counter() - t0
    return {
        "wall_s": wall,
        "events": sim.engine.steps,
        "epochs": summary["epochs"],
        "z_final": summary["z_final"],
        "decision_ms_p99": summary["decision_ms_p99"],
        "sim": sim,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--instance", default="L-15")
    ap.add_argument("--policy", default="csgh")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeat", type=int, default=3, help="episodes per system; the median is reported")
    ap.add_argument("--profile", action="store_true", help="print the top functions by cumulative time")
    args = ap.parse_args()
    print(
        f"# {args.instance} under {args.policy}, seed {args.seed}, median of {args.repeat};"
        f" python {platform.python_version()}"
    )
    print("| system | wall s | events | events/s | epochs | decision ms p99 | z_final |")
    print("|---|---|---|---|---|---|---|")
    for system in ("hai", "exotec"):
        runs = [episode(args.instance, system, args.policy, args.seed) for _ in range(args.repeat)]
        wall = statistics.median(r["wall_s"] for r in runs)
        r = runs[0]
        print(
            f"| {system} | {wall:.2f} | {r['events']} | {r['events'] / wall:,.0f} | {r['epochs']}"
            f" | {r['decision_ms_p99']:.2f} | {r['z_final']} |"
        )
    if args.profile:
        for system in ("hai", "exotec"):
            prof = cProfile.Profile()
            prof.enable()
            episode(args.instance, system, args.policy, args.seed)
            prof.disable()
            print(f"\n## profile, {system}")
            pstats.Stats(prof).sort_stats("cumulative").print_stats(12)


if __name__ == "__main__":
    main()
