"""What bounding the tote stage's stations costs: C-SGH on a many-station shift, unbounded
and with ``EpochPipeline.tote_stations`` (the stations with the most buffer room).

The tote stage builds a task for every uncovered demand of every station with room, each
epoch a robot is idle; on L-15x4 (100 stations) that is most of the run. Prints wall time,
epochs and tote moves per bound.

    python bench/tote_stage_bound.py --size L-15x4 --bounds none,25
"""

from __future__ import annotations

import argparse
import time

from olsf.policies.registry import make_policy
from olsf.simulator.instances import generate
from olsf.simulator.simulation import Simulation


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--size", default="L-15x4")
    ap.add_argument("--system", default="hai", choices=("hai", "exotec"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--bounds", default="none,25", help="comma list of station bounds; none: unbounded")
    args = ap.parse_args()
    instance = generate(args.size, args.system, args.seed)
    print(f"{args.size} {args.system} seed {args.seed}: {len(instance.layout.stations)} stations\n")
    print("| tote_stations | simulate s | epochs | z_final |")
    print("|---|---|---|---|")
    for bound in args.bounds.split(","):
        policy = make_policy("csgh")
        policy.tote_stations = None if bound == "none" else int(bound)
        started = time.perf_counter()
        summary = Simulation(instance, policy, seed=args.seed).run()
        wall = time.perf_counter() - started
        print(f"| {bound} | {wall:.1f} | {summary.epochs} | {summary.z_final} |", flush=True)


if __name__ == "__main__":
    main()
