"""Seeded golden scenarios: these figures must not drift silently.

A change to the simulator or a baseline that moves them must update them here, on
purpose, and say why in its commit.
"""

import pytest

from olsf.policies.registry import make_policy
from olsf.simulator.instances import generate
from olsf.simulator.simulation import Simulation

GOLDEN = {  # (set, system, policy): (z_final, makespan_s), seed 0
    ("S-3", "hai", "r3"): (50, 253.6),
    ("S-3", "hai", "g3"): (50, 264.7),
    ("S-3", "hai", "csgh"): (42, 230.9),
    ("S-3", "exotec", "r3"): (58, 187.188),
    ("S-3", "exotec", "g3"): (56, 209.488),
    ("S-3", "exotec", "csgh"): (43, 132.512),
    ("L-2", "hai", "r3"): (266, 489.52),
    ("L-2", "hai", "g3"): (232, 444.58),
    ("L-2", "hai", "csgh"): (200, 386.0),
    ("L-2", "exotec", "r3"): (260, 350.438),
    ("L-2", "exotec", "g3"): (246, 345.4),
    ("L-2", "exotec", "csgh"): (234, 341.638),
}


@pytest.mark.parametrize("key", sorted(GOLDEN), ids=lambda k: "-".join(k))
def test_golden_figures(key):
    name, system, policy = key
    summary = Simulation(generate(name, system, 0), make_policy(policy)).run()
    assert (summary["z_final"], summary["makespan_s"]) == GOLDEN[key]
