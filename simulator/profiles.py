"""Order profiles: what the orders and the stock look like, as named members of one family.

A profile is a versioned part of the instance generator (``simulator/instances.py``). The
named ones are ``default`` (every table before profiles existed was made on it) and
``paper`` (calibrated to the paper's R³ tote moves, ``bench/calibrate_profile.py``). Both
are members of a documented *family* (``FAMILY``: one range per field, docs/simulator.md),
from which a seed draws one member reproducibly:

* ``family:SEED``: a member of the family outside the held-out corner, what training and
  tuning may draw from;
* ``holdout:SEED``: a member of the held-out corner only: very large baskets (mean lines
  per order 10 or more) on a flat Zipf popularity (exponent 0.5 or less). Nothing trains or
  tunes on it; it is there to say whether a policy travels to baskets it never saw.

A member is drawn from ``np.random.default_rng([FAMILY_SALT, kind, seed])``, so the
instance generator's own stream (seeded by set, system and instance seed) is untouched.
"""

from __future__ import annotations

import math
import re
from dataclasses import asdict, dataclass

import numpy as np

POPULARITY_LAWS = ("abc", "zipf")


@dataclass(frozen=True)
class OrderProfile:
    """What the orders and the stock look like: a versioned part of the generator."""

    name: str
    version: int
    abc_classes: tuple[tuple[float, float], ...]  # (share of SKUs, share of lines), A then B then C
    mean_extra_lines: float  # lines per order: 1 + min(max_lines - 1, G), G geometric of this mean
    max_lines: int
    line_qty: tuple[int, int]  # units per line, uniform
    tote_qty: tuple[int, int]  # units per tote, uniform
    min_totes_per_sku: int = 2  # stock depth: every SKU has this many totes, the rest by popularity
    priority_p: tuple[float, float, float] = (0.7, 0.2, 0.1)
    # larger assortments, larger baskets: the mean lines per order times (SKUs / 60) ** this
    lines_growth: float = 0.0
    initial_order_share: float = 0.2  # L sets: orders present at t = 0
    arrival_utilisation: float = 0.85  # L sets: the Poisson rate loads stations to this share of pick capacity
    popularity: str = "abc"  # "abc": abc_classes; "zipf": weight of the SKU of rank r is 1 / (r + 1) ** zipf_s
    zipf_s: float = 1.0
    sku_scale: float = 1.0  # assortment size: the set's SKUs (Table 1) times this

    def describe(self) -> dict:
        """The member's parameters (those of its popularity law only)."""
        params = asdict(self)
        params.pop("zipf_s" if self.popularity == "abc" else "abc_classes")
        return params


DEFAULT_PROFILE = OrderProfile(
    "default", 1, ((0.2, 0.80), (0.3, 0.15), (0.5, 0.05)), mean_extra_lines=2.0, max_lines=10, line_qty=(1, 3),
    tote_qty=(10, 30),
)  # fmt: skip
PAPER_PROFILE = OrderProfile(
    "paper", 1, ((0.2, 0.35), (0.3, 0.35), (0.5, 0.30)), mean_extra_lines=10.0, max_lines=40, line_qty=(1, 6),
    tote_qty=(4, 12), lines_growth=0.22,
)  # fmt: skip
PROFILES: dict[str, OrderProfile] = {p.name: p for p in (DEFAULT_PROFILE, PAPER_PROFILE)}

FAMILY_VERSION = 1
FAMILY_SALT = 0x0F5A
#: The family's ranges, one per field a member draws (docs/simulator.md has the table).
#: ``default`` and ``paper`` lie inside every range.
FAMILY: dict[str, tuple[float, float]] = {
    "mean_lines": (1.3, 20.0),  # lines per order (1 + mean_extra_lines), log-uniform
    # max lines per order: uniform from max(10, 2 x mean lines) to 40
    "abc_top_share": (0.3, 0.9),  # abc law: the line share of the top 20% of SKUs (class A)
    "abc_mid_share": (0.5, 0.8),  # abc law: class B's (the next 30%) share of the lines A leaves
    "zipf_s": (0.2, 1.3),  # zipf law: the exponent
    "sku_scale": (0.6, 1.5),  # log-uniform
    "line_qty_max": (1, 8),  # units per line uniform 1..this
    "tote_qty_min": (3, 15),
    "tote_qty_span": (4, 25),  # tote_qty = (min, min + span)
    "min_totes_per_sku": (1, 3),
    "lines_growth": (0.0, 0.25),
    "initial_order_share": (0.05, 0.5),
    "arrival_utilisation": (0.6, 1.0),
}
HOLDOUT_MIN_MEAN_LINES = 10.0
HOLDOUT_MAX_ZIPF_S = 0.5
_KINDS = {"family": 1, "holdout": 2}
_MEMBER = re.compile(r"(family|holdout):(\d{1,9})")
KNOWN_PROFILES = "default, paper, family:SEED, holdout:SEED (family, holdout: one member per instance seed)"


def in_holdout(p: OrderProfile) -> bool:
    """The held-out corner: very large baskets on a flat Zipf popularity."""
    return (
        p.popularity == "zipf" and p.zipf_s <= HOLDOUT_MAX_ZIPF_S and 1 + p.mean_extra_lines >= HOLDOUT_MIN_MEAN_LINES
    )


def _log_uniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def _int_in(rng: np.random.Generator, field: str) -> int:
    lo, hi = FAMILY[field]
    return int(rng.integers(int(lo), int(hi) + 1))


def _draw(name: str, rng: np.random.Generator, *, holdout: bool) -> OrderProfile:
    lo, hi = FAMILY["mean_lines"]
    mean_lines = _log_uniform(rng, HOLDOUT_MIN_MEAN_LINES if holdout else lo, hi)
    popularity = "zipf" if holdout or rng.random() < 0.5 else "abc"
    s_lo, s_hi = FAMILY["zipf_s"]
    zipf_s = float(rng.uniform(s_lo, HOLDOUT_MAX_ZIPF_S if holdout else s_hi))
    top = float(rng.uniform(*FAMILY["abc_top_share"]))
    mid = (1 - top) * float(rng.uniform(*FAMILY["abc_mid_share"]))
    tote_min = _int_in(rng, "tote_qty_min")
    return OrderProfile(
        name,
        FAMILY_VERSION,
        ((0.2, round(top, 4)), (0.3, round(mid, 4)), (0.5, round(1 - top - mid, 4))),
        mean_extra_lines=round(mean_lines - 1, 4),
        max_lines=int(rng.integers(max(10, math.ceil(2 * mean_lines)), 41)),
        line_qty=(1, _int_in(rng, "line_qty_max")),
        tote_qty=(tote_min, tote_min + _int_in(rng, "tote_qty_span")),
        min_totes_per_sku=_int_in(rng, "min_totes_per_sku"),
        lines_growth=round(float(rng.uniform(*FAMILY["lines_growth"])), 4),
        initial_order_share=round(float(rng.uniform(*FAMILY["initial_order_share"])), 4),
        arrival_utilisation=round(float(rng.uniform(*FAMILY["arrival_utilisation"])), 4),
        popularity=popularity,
        zipf_s=round(zipf_s, 4) if popularity == "zipf" else 1.0,
        sku_scale=round(_log_uniform(rng, *FAMILY["sku_scale"]), 4),
    )


def family_member(kind: str, seed: int) -> OrderProfile:
    """Member ``seed`` of the family (``kind="family"``, the held-out corner excluded) or of
    the held-out corner (``kind="holdout"``); the same seed always gives the same member."""
    rng = np.random.default_rng([FAMILY_SALT, _KINDS[kind], seed])
    name = f"{kind}:{seed}"
    while True:  # rejection keeps the training family out of the corner; a handful of draws at most
        member = _draw(name, rng, holdout=kind == "holdout")
        if (kind == "holdout") == in_holdout(member):
            return member


def member_for(profile: str, seed: int) -> str:
    """The profile of the instance drawn from ``seed``: ``family`` or ``holdout`` alone mean
    one member per instance seed (``family:SEED``); any other name is itself."""
    return f"{profile}:{seed}" if profile in _KINDS else profile


def check_spec(spec: str) -> str:
    """A profile name, or ``family`` / ``holdout`` (a member per seed); a ValueError names the rule."""
    if spec not in _KINDS:
        profile_named(spec)
    return spec


def check_trainable(spec: str) -> str:
    """A profile spec that training and tuning may draw from: not the held-out corner."""
    check_spec(spec)
    if spec == "holdout" or spec.startswith("holdout:"):
        raise ValueError(
            f"{spec!r} is the held-out corner of the profile family: for evaluation only, never trained or tuned on"
        )
    return spec


def profile_named(name: str) -> OrderProfile:
    """``default``, ``paper``, ``family:SEED`` or ``holdout:SEED``."""
    if name in PROFILES:
        return PROFILES[name]
    m = _MEMBER.fullmatch(name)
    if m is None:
        raise ValueError(f"unknown order profile {name!r}; known: {KNOWN_PROFILES}")
    return family_member(m.group(1), int(m.group(2)))
