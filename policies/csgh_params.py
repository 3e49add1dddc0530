"""C-SGH's parameters, and the named settings the registry offers.

``CSGHParams()`` is the setting chosen by the first grid search (4 of the parameters, on
training seeds 1000-1001; docs/baselines.md): the preset ``csgh-v1``, so that earlier
tables can be rerun. ``TUNED``, the default of ``csgh`` (and so the service's fallback),
is one setting per system from a coordinate search over all the parameters on training
seeds 10000-10001 over L-2..L-14, checked on seeds 10002-10004:

    python bench/tune_csgh.py --system hai --workers 1 --out runs/tune_csgh
    python bench/tune_csgh.py --system exotec --workers 1 --out runs/tune_csgh

(commit 2c696b2; ``runs/tune_csgh/<system>/best.json``, copied to docs/results/).

``FAMILY_TUNED`` (the preset ``csgh-family``) is the same search started from ``TUNED`` on
shifts drawn from the order-profile family (one member per training seed, the held-out
corner excluded), the C-SGH a policy trained on the family is compared with:

    python bench/tune_csgh.py --system hai|exotec --profile family --start tuned --workers 1 --out runs/tune_csgh_family

(commit 2275c42; ``docs/results/tune_csgh/<system>-family-best.json``). A winner replaces
the starting point only if it is better on the check seeds too: on ``exotec`` it was not,
and ``FAMILY_TUNED`` is ``TUNED`` there.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class CSGHParams:
    alpha: float = 1.0  # weight of the batching utility
    beta: float = 8.0  # weight of robot minutes (only beta / alpha matters to the matching)
    window: float = 1000  # pending orders in the active pool
    pool_weight: float = 0.5  # a pool order's share in f_batch next to an open order's
    transfer_bonus: float = 1.0  # utility of saving a return and a retrieval
    return_utility: float = 0.5  # base utility of taking an unneeded tote home
    age_scale_s: float = 600.0  # waiting this long is worth one SKU of affinity
    priority_weight: float = 0.5  # affinity of one priority level
    prefer_large: float = 1.0  # 1: fetch the fullest stored tote, 0: the nearest that covers the gap
    hold_reserve: float = 2  # buffer room a station keeps free while it holds totes (at least 1)
    hold_share: float = 0.05  # hold an unneeded tote if this share of orders seen so far needs its SKU


#: the first grid search's setting (docs/baselines.md), for both systems
V1 = CSGHParams()

#: bench/tune_csgh.py's winners (module docstring); the fields not named are V1's
TUNED: dict[str, CSGHParams] = {
    "hai": CSGHParams(beta=16.0, window=64, pool_weight=0.0, transfer_bonus=4.0, hold_reserve=1),
    "exotec": CSGHParams(beta=4.0, return_utility=0.0, priority_weight=0.0, hold_reserve=1, hold_share=0.02),
}

#: the family search's winners (module docstring); the fields not named are V1's
FAMILY_TUNED: dict[str, CSGHParams] = {
    "hai": CSGHParams(beta=32.0, window=256, pool_weight=0.0, transfer_bonus=4.0, return_utility=2.0, hold_reserve=1),
    "exotec": TUNED["exotec"],  # the search's one change (pool_weight 2) was worse on the check seeds: not taken
}

#: a setting for every system, or one for all
Preset = CSGHParams | Mapping[str, CSGHParams]


def for_system(preset: Preset, system: str) -> CSGHParams:
    return preset if isinstance(preset, CSGHParams) else preset[system]


def tuned_on(profile: str) -> tuple[str, dict[str, CSGHParams]]:
    """The C-SGH tuned on the data a learner trained on ``profile`` sees, by preset name: the
    family's search for ``family`` (and one of its members), ``csgh``'s otherwise. It is both
    the teacher of the online heads and the reference their training is scored against."""
    if profile == "family" or profile.startswith("family:"):
        return "csgh-family", FAMILY_TUNED
    return "csgh", TUNED


#: the coordinate searches' moves (bench/tune_csgh.py, olsf train site): parameter -> candidate
#: values given its current value ``v`` (the current one is skipped)
CANDIDATES = {
    "beta": lambda v: [v / 2, v * 2],
    "window": lambda v: [16, 64, 256, 1000],
    "pool_weight": lambda v: [0.0, 0.25, 1.0, 2.0],
    "transfer_bonus": lambda v: [0.0, 2.0, 4.0],
    "return_utility": lambda v: [0.0, 1.0, 2.0],
    "age_scale_s": lambda v: [v / 3, v * 3],
    "priority_weight": lambda v: [0.0, 1.0],
    "prefer_large": lambda v: [1.0 - v],
    "hold_reserve": lambda v: [1, 3],  # 0 acts as 1 (a holding station keeps a place free)
    "hold_share": lambda v: [0.0, 0.02, 0.15],
}
