"""R³'s tote moves on an order profile against the paper's R³ figures (its Tables 3-6).

The paper does not publish its order profile; its R³ column is what the ``paper`` profile
is calibrated to (within 15% at L-1, L-5, L-10 and L-15 on both systems). Prints, per
system and set, the mean z_final over the seeds, the paper's figure and the ratio.

    python bench/calibrate_profile.py --profile paper --seeds 2
    python bench/calibrate_profile.py --profile paper --set mean_extra_lines=9 --set lines_growth=0.25
"""

from __future__ import annotations

import argparse
import ast
import time
from dataclasses import replace

from olsf.policies.registry import make_policy
from olsf.simulator.instances import generate
from olsf.simulator.profiles import profile_named
from olsf.simulator.simulation import Simulation

#: the paper's R³ tote moves (Tables 3-6)
PAPER_R3 = {
    "hai": {"L-1": 985, "L-5": 2219, "L-10": 4823, "L-15": 12584},
    "exotec": {"L-1": 1045, "L-5": 2340, "L-10": 5127, "L-15": 13656},
}
TOLERANCE = 0.15


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--profile", default="paper")
    ap.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE", help="override a profile field")
    ap.add_argument("--seeds", type=int, default=2, help="seeds per set (default 2)")
    ap.add_argument("--sets", default="L-1,L-5,L-10,L-15")
    args = ap.parse_args()
    profile = profile_named(args.profile)
    for item in args.set:
        field, _, value = item.partition("=")
        profile = replace(profile, **{field: ast.literal_eval(value)})
    print(f"profile {profile}\n")
    print("| system | set | R3 z_final (mean) | paper | ratio | within 15% |")
    print("|---|---|---|---|---|---|")
    worst = 0.0
    for system, figures in PAPER_R3.items():
        for name in args.sets.split(","):
            t = time.perf_counter()
            zs = [
                Simulation(generate(name, system, s, profile), make_policy("r3"), seed=s).run().z_final
                for s in range(args.seeds)
            ]
            z = sum(zs) / len(zs)
            ratio = z / figures[name]
            worst = max(worst, abs(ratio - 1))
            print(
                f"| {system} | {name} | {z:.0f} | {figures[name]} | {ratio:.3f} | "
                f"{'yes' if abs(ratio - 1) <= TOLERANCE else 'no'} |  ({time.perf_counter() - t:.0f} s)",
                flush=True,
            )
    print(f"\nworst deviation {worst:.1%} (goal <= {TOLERANCE:.0%})")


if __name__ == "__main__":
    main()
