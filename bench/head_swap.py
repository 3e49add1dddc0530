"""Which learned head costs tote moves online: C-SGH with some stages' choosers made learned heads.

    python bench/head_swap.py [--instances L-3,L-5] [--systems hai,exotec] [--seed 0]

Each column is one combination of the epoch pipeline's choosers (``VARIANTS``: the stages
whose chooser is the ``bq`` head; the others are C-SGH's); it prints
z_final for each. ``csgh`` and ``bq`` are the two ends.
"""

from __future__ import annotations

import argparse
import sys

from olsf.policies.csgh import csgh
from olsf.policies.learned.bq import bq
from olsf.simulator.instances import generate
from olsf.simulator.simulation import Simulation

#: column -> the stages decided by learned heads
VARIANTS: dict[str, tuple[str, ...]] = {
    "csgh": (),
    "order head": ("order",),
    "tote head": ("tote",),
    "hold head": ("hold",),
    "robot head": ("robot",),
    "bq": ("order", "tote", "hold", "robot"),
}


def policy(stages: tuple[str, ...]):
    return bq(stages=stages, name="+".join(stages)) if stages else csgh()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--instances", default="L-3,L-5")
    parser.add_argument("--systems", default="hai,exotec")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    print("| instance | system | " + " | ".join(VARIANTS) + " |")
    print("|---|---|" + "---|" * len(VARIANTS))
    for name in args.instances.split(","):
        for system in args.systems.split(","):
            inst = generate(name, system, args.seed)
            z = [Simulation(inst, policy(s), seed=args.seed).run()["z_final"] for s in VARIANTS.values()]
            print(f"| {name} | {system} | " + " | ".join(str(v) for v in z) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
