"""Seeded golden scenarios: these figures must not drift silently.

A change to the simulator or a baseline that moves them must update them here, on
purpose, and say why in its commit.
"""

import json
from dataclasses import asdict
from pathlib import Path

import pytest

from olsf.policies.csgh_params import FAMILY_TUNED, TUNED
from olsf.policies.registry import make_policy
from olsf.simulator.instances import generate
from olsf.simulator.simulation import Simulation

ROOT = Path(__file__).resolve().parents[1]

GOLDEN = {  # (set, system, policy): (z_final, makespan_s), seed 0
    ("S-3", "hai", "r3"): (50, 253.6),
    ("S-3", "hai", "g3"): (50, 264.7),
    ("S-3", "hai", "csgh-v1"): (42, 230.9),
    ("S-3", "exotec", "r3"): (58, 187.188),
    ("S-3", "exotec", "g3"): (56, 209.488),
    ("S-3", "exotec", "csgh-v1"): (43, 132.512),
    ("L-2", "hai", "r3"): (266, 489.52),
    ("L-2", "hai", "g3"): (232, 444.58),
    ("L-2", "hai", "csgh-v1"): (200, 386.0),
    ("L-2", "exotec", "r3"): (260, 350.438),
    ("L-2", "exotec", "g3"): (246, 345.4),
    ("L-2", "exotec", "csgh-v1"): (234, 341.638),
    # the re-tuned C-SGH (issue 10): new figures on purpose, from its new parameters only
    ("S-3", "hai", "csgh"): (42, 239.2),
    ("S-3", "exotec", "csgh"): (45, 142.262),
    ("L-2", "hai", "csgh"): (203, 400.6),
    ("L-2", "exotec", "csgh"): (220, 331.0),
    # the shipped learned policies (current: order head version 5; mappo-order-tote-hold-2),
    # recorded at commit d2d292b: a new model or feature change moves them, on purpose
    ("S-3", "hai", "bq-order"): (42, 231.3),
    ("S-3", "hai", "mappo"): (43, 221.5),
    ("S-3", "exotec", "bq-order"): (48, 149.187),
    ("S-3", "exotec", "mappo"): (50, 160.237),
    ("L-2", "hai", "bq-order"): (190, 354.06),
    ("L-2", "hai", "mappo"): (200, 372.78),
    ("L-2", "exotec", "bq-order"): (186, 318.468),
    ("L-2", "exotec", "mappo"): (187, 320.965),
}


@pytest.mark.parametrize("key", sorted(GOLDEN), ids=lambda k: "-".join(k))
def test_golden_figures(key):
    name, system, policy = key
    summary = Simulation(generate(name, system, 0), make_policy(policy, system=system)).run()
    assert (summary.z_final, summary.makespan_s) == GOLDEN[key]


@pytest.mark.parametrize("system", ["hai", "exotec"])
def test_the_tuned_preset_is_the_recorded_tuning_result(system):
    """csgh's default is what bench/tune_csgh.py wrote (docs/results/tune_csgh/), field for field."""
    recorded = json.loads((ROOT / "docs/results/tune_csgh" / f"{system}-best.json").read_text())
    assert asdict(TUNED[system]) == recorded["params"]
    assert recorded["search_seeds"][0] >= 10_000 and min(recorded["check_seeds"]) >= 10_000  # training seeds only


@pytest.mark.parametrize("system", ["hai", "exotec"])
def test_the_family_preset_is_the_family_search_where_it_held(system):
    """csgh-family is what bench/tune_csgh.py --profile family wrote where its winner beat the
    start (TUNED) on the check seeds as well, and TUNED itself where it did not."""
    recorded = json.loads((ROOT / "docs/results/tune_csgh" / f"{system}-family-best.json").read_text())
    assert recorded["profile"] == "family" and "--start tuned" in recorded["command"]
    assert min(recorded["search_seeds"] + recorded["check_seeds"]) >= 10_000  # training seeds only
    held = recorded["check_score"] < recorded["default_check_score"]
    assert asdict(FAMILY_TUNED[system]) == (recorded["params"] if held else asdict(TUNED[system]))
