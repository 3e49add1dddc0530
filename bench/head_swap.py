"""Which learned head gains or costs tote moves online: C-SGH with some stages' choosers made learned heads.

    python bench/head_swap.py [--instances L-3,L-5] [--systems hai,exotec] [--seed 0] [--profile default]

Each column is one combination of the epoch pipeline's choosers (``VARIANTS``: the stages
whose chooser is the ``bq`` head; the others are C-SGH's); it prints z_final for each.
``csgh`` and ``bq`` are the two ends. One more column, ``fewest-new rule``, is a control for
the order head: C-SGH with an order chooser that takes the first row of the order stage's
own ranking (the (order, station) pair adding the fewest new SKUs to its station, then the
most shared, then first in line), on the same rows the head chooses from.
"""

from __future__ import annotations

import argparse
import sys

from olsf.features.actions import drive
from olsf.features.order import K_DEFAULT
from olsf.policies.compose import compose, csgh
from olsf.policies.csgh_params import TUNED
from olsf.policies.learned.bq import bq
from olsf.policies.learned.rows import OrderRows
from olsf.policies.pipeline import Epoch, EpochPipeline
from olsf.simulator.instances import generate
from olsf.simulator.profiles import KNOWN_PROFILES, member_for
from olsf.simulator.simulation import Simulation
from olsf.stages.spec import STAGE_NAMES

#: column -> the stages decided by learned heads
VARIANTS: dict[str, tuple[str, ...]] = {
    "csgh": (),
    "order head": ("order",),
    "tote head": ("tote",),
    "hold head": ("hold",),
    "robot head": ("robot",),
    "bq": STAGE_NAMES,
}


class FewestNewOrder:
    """An order chooser that answers every row question with the ranking's first row."""

    def __init__(self):
        self.rows = OrderRows()

    def reset(self, instance, seed: int) -> None:
        pass

    def open_orders(self, epoch: Epoch) -> None:
        drive(self.rows.steps(epoch), lambda sub: sub.observe(K_DEFAULT).keys[1])


def fewest_new_rule() -> EpochPipeline:
    return compose("fewest-new", params=TUNED, choosers={"order": FewestNewOrder()})


def policy(stages: tuple[str, ...]):
    return bq(stages=stages, name="+".join(stages)) if stages else csgh()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--instances", default="L-3,L-5")
    parser.add_argument("--systems", default="hai,exotec")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--profile", default="default", help=f"order profile: {KNOWN_PROFILES}")
    args = parser.parse_args()
    print("| instance | system | " + " | ".join(VARIANTS) + " | fewest-new rule |")
    print("|---|---|" + "---|" * (len(VARIANTS) + 1))
    for name in args.instances.split(","):
        for system in args.systems.split(","):
            inst = generate(name, system, args.seed, member_for(args.profile, args.seed))
            z = [Simulation(inst, policy(s), seed=args.seed).run().z_final for s in VARIANTS.values()]
            z.append(Simulation(inst, fewest_new_rule(), seed=args.seed).run().z_final)
            print(f"| {name} | {system} | " + " | ".join(str(v) for v in z) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
