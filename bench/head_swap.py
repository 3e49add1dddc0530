"""Which learned head costs tote moves online: C-SGH with one stage's choice made by its head.

    python bench/head_swap.py [--instances L-3,L-5] [--systems hai,exotec] [--seed 0]

Prints z_final for C-SGH, C-SGH with the order, tote or robot choice taken by the ``bq``
head (the other two stages C-SGH's own), and the full ``bq`` policy.
"""

from __future__ import annotations

import argparse
import sys

from olsf.policies.csgh import CSGHPolicy
from olsf.policies.learned.bq import BQPolicy
from olsf.simulator.instances import generate
from olsf.simulator.simulation import Simulation

#: the BQPolicy methods that hold each head's choice (C-SGH's own are the fallback)
HEAD_METHODS = {"order": ("_open_orders",), "tote": ("_pick_tote", "_tasks"), "robot": ("_assign",)}


def with_heads(heads: tuple[str, ...]) -> BQPolicy:
    """A BQPolicy that uses only ``heads``; the other stages decide as C-SGH does."""
    overrides = {
        m: getattr(CSGHPolicy, m) for stage, methods in HEAD_METHODS.items() if stage not in heads for m in methods
    }
    return type("Swap", (BQPolicy,), overrides)()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--instances", default="L-3,L-5")
    parser.add_argument("--systems", default="hai,exotec")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    variants = {
        "csgh": (),
        "order head": ("order",),
        "tote head": ("tote",),
        "robot head": ("robot",),
        "bq": ("order", "tote", "robot"),
    }
    print("| instance | system | " + " | ".join(variants) + " |")
    print("|---|---|" + "---|" * len(variants))
    for name in args.instances.split(","):
        for system in args.systems.split(","):
            inst = generate(name, system, args.seed)
            z = [Simulation(inst, with_heads(h), seed=args.seed).run()["z_final"] for h in variants.values()]
            print(f"| {name} | {system} | " + " | ".join(str(v) for v in z) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
