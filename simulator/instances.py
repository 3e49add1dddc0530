"""The paper's instance sets (Table 1) and a seeded generator for them.

Sizes (SKUs, orders, robots, stations, totes) are exactly those of Table 1. Everything
else is drawn from ``np.random.default_rng([seed, set index, system index])`` within the
ranges below, documented in docs/simulator.md. What the orders and the stock look like is
an order profile (``simulator/profiles.py``); the ranges below are the ``default`` one:

* SKU popularity, ABC: 20% of SKUs (class A) carry 80% of the line weight, 30% (B) 15%,
  50% (C) 5%; uniform within a class; ranks shuffled.
* Lines per order: ``1 + min(9, G)`` with G geometric on {0, 1, ...} of mean 2, distinct
  SKUs drawn by popularity; qty per line uniform 1-3; priority 0/1/2 with p 0.7/0.2/0.1.
* Totes: every SKU gets 2, the rest are spread by popularity (multinomial); qty uniform
  10-30 per tote, raised evenly where a SKU's demand would exceed its stock.
* Storage: ``ceil(totes / STORAGE_FILL)`` locations on the system's rack levels, about 4
  bays per aisle; totes on distinct locations drawn uniformly.
* Stations: in a row ``STATION_SETBACK_M`` in front of aisle 0, evenly spread along x;
  slots 2-4 (S) or 4-8 (L) and buffer 4-6 (S) or 6-10 (L), the same at every station.
* Robots: start on uniformly drawn floor points of the storage grid.
* Arrivals: S sets are static (all at t = 0). L sets put 20% of orders at t = 0 and the
  rest in a Poisson stream at the rate that loads stations to ``ARRIVAL_UTILISATION`` of
  their estimated pick capacity.
"""

from __future__ import annotations

import math
import re

import numpy as np

from olsf.simulator import defaults
from olsf.simulator.domain import (
    SYSTEMS,
    Instance,
    InstanceSize,
    Layout,
    Order,
    OrderLine,
    Robot,
    Station,
    System,
    Tote,
)
from olsf.simulator.profiles import OrderProfile, profile_named

TABLE_1: tuple[InstanceSize, ...] = tuple(
    InstanceSize(name, skus, orders, robots, stations, totes, static=name.startswith("S"))
    for name, skus, orders, robots, stations, totes in [
        ("S-1", 20, 10, 3, 3, 100),
        ("S-2", 25, 12, 4, 3, 125),
        ("S-3", 30, 14, 4, 4, 150),
        ("S-4", 35, 15, 5, 4, 175),
        ("S-5", 40, 15, 5, 5, 200),
        ("S-6", 45, 16, 5, 5, 225),
        ("S-7", 50, 18, 6, 5, 250),
        ("S-8", 55, 18, 6, 6, 275),
        ("S-9", 60, 20, 6, 6, 300),
        ("L-1", 60, 50, 10, 5, 500),
        ("L-2", 80, 60, 15, 5, 650),
        ("L-3", 100, 70, 20, 5, 800),
        ("L-4", 120, 80, 25, 10, 1000),
        ("L-5", 140, 90, 30, 10, 1200),
        ("L-6", 160, 100, 35, 10, 1400),
        ("L-7", 180, 110, 40, 15, 1600),
        ("L-8", 200, 120, 45, 15, 1800),
        ("L-9", 220, 130, 50, 15, 2000),
        ("L-10", 250, 150, 55, 15, 2200),
        ("L-11", 300, 180, 60, 20, 2500),
        ("L-12", 350, 210, 60, 20, 3000),
        ("L-13", 400, 250, 65, 20, 3500),
        ("L-14", 500, 300, 65, 20, 4000),
        ("L-15", 600, 350, 70, 25, 5000),
    ]
)
#: beyond the paper: a whole shift of a large site (issue 13's scale benchmark, bench/shift_scale.py)
SHIFT_SIZES: tuple[InstanceSize, ...] = (
    InstanceSize("L-15x4", 2400, 1400, 280, 100, 20_000, static=False),  # L-15, everything four times
    InstanceSize("XL", 6000, 20_000, 300, 40, 60_000, static=False),
)
KNOWN = "S-1..S-9, L-1..L-15, L-15x4, XL"
SIZES: dict[str, InstanceSize] = {s.name: s for s in TABLE_1 + SHIFT_SIZES}


BAYS_PER_AISLE = 4
SLOTS = {"S": (2, 4), "L": (4, 8)}
BUFFER = {"S": (4, 6), "L": (6, 10)}


class UnknownInstanceSet(ValueError):
    pass


def expand_names(spec: str) -> list[str]:
    """``"L-1..L-3,S-2"`` -> ``["L-1", "L-2", "L-3", "S-2"]``."""
    names: list[str] = []
    for part in filter(None, (p.strip() for p in spec.split(","))):
        m = re.fullmatch(r"([SL])-(\d+)\.\.([SL])-(\d+)", part)
        if m:
            if m.group(1) != m.group(3):
                raise UnknownInstanceSet(f"range {part!r} mixes S and L sets")
            lo, hi = int(m.group(2)), int(m.group(4))
            names += [f"{m.group(1)}-{k}" for k in range(lo, hi + 1)]
        else:
            names.append(part)
    for name in names:
        if name not in SIZES:
            raise UnknownInstanceSet(f"unknown instance set {name!r}; known: {KNOWN}")
    return names


def generate(name: str, system: System, seed: int, profile: str | OrderProfile = "default") -> Instance:
    """Set ``name`` of Table 1 for ``system``, drawn from ``seed`` on the order profile."""
    profile = profile if isinstance(profile, OrderProfile) else profile_named(profile)
    if name not in SIZES:
        raise UnknownInstanceSet(f"unknown instance set {name!r}; known: {KNOWN}")
    if system not in SYSTEMS:
        raise ValueError(f"unknown system {system!r}; known: {', '.join(SYSTEMS)}")
    size = SIZES[name]
    rng = np.random.default_rng([seed, (TABLE_1 + SHIFT_SIZES).index(size), SYSTEMS.index(system)])
    scale = "S" if size.static else "L"

    n_skus = size.skus if profile.sku_scale == 1.0 else max(1, min(size.totes, round(size.skus * profile.sku_scale)))
    skus = tuple(f"K{i:04d}" for i in range(n_skus))
    weights = _popularity(n_skus, profile, rng)
    orders = _orders(size, skus, weights, profile, rng)
    layout = _layout(size, system, scale, rng)
    totes = _totes(size, skus, weights, orders, layout, profile, rng)
    robots = _robots(size, layout, rng)
    return Instance(
        name=name,
        system=system,
        seed=seed,
        layout=layout,
        robot_model=defaults.ROBOT_SPECS[system],
        station_model=defaults.STATION_SPEC,
        robots=robots,
        skus=skus,
        totes=totes,
        orders=orders,
    )


def _popularity(n: int, profile: OrderProfile, rng: np.random.Generator) -> np.ndarray:
    if profile.popularity == "zipf":
        weights = 1.0 / np.arange(1, n + 1) ** profile.zipf_s
        rng.shuffle(weights)
        return weights / weights.sum()
    weights = np.empty(n)
    start = 0
    classes = profile.abc_classes
    for k, (sku_share, line_share) in enumerate(classes):
        count = n - start if k == len(classes) - 1 else max(1, round(n * sku_share))
        weights[start : start + count] = line_share / count
        start += count
    rng.shuffle(weights)
    return weights / weights.sum()


def _orders(size: InstanceSize, skus, weights: np.ndarray, profile: OrderProfile, rng: np.random.Generator):
    n = size.orders
    arrivals = np.zeros(n)
    mean_extra = profile.mean_extra_lines
    if profile.lines_growth:
        mean_extra = (1 + mean_extra) * (len(skus) / 60) ** profile.lines_growth - 1
    if not size.static:
        station_s_per_order = (1 + mean_extra) * (
            defaults.STATION_SPEC.t_present_s + np.mean(profile.line_qty) * defaults.STATION_SPEC.t_pick_unit_s
        )
        rate = profile.arrival_utilisation * size.stations / station_s_per_order
        n0 = round(n * profile.initial_order_share)
        arrivals[n0:] = np.cumsum(rng.exponential(1.0 / rate, size=n - n0))
    orders = []
    p_extra = 1.0 / (1.0 + mean_extra)
    for i in range(n):
        n_lines = min(1 + min(profile.max_lines - 1, int(rng.geometric(p_extra)) - 1), len(skus))
        picked = rng.choice(len(skus), size=n_lines, replace=False, p=weights)
        qtys = rng.integers(profile.line_qty[0], profile.line_qty[1] + 1, size=n_lines)
        lines = tuple(OrderLine(skus[k], int(q)) for k, q in zip(sorted(picked), qtys))
        priority = int(rng.choice(3, p=profile.priority_p))
        orders.append(Order(f"O{i:04d}", round(float(arrivals[i]), 3), priority, lines))
    return tuple(orders)


def storage_shape(n_totes: int, system: System) -> tuple[int, int]:
    """(bays, aisles) of racks that hold ``n_totes`` at ``STORAGE_FILL``, about 4 bays an aisle."""
    cells = math.ceil(math.ceil(n_totes / defaults.STORAGE_FILL) / defaults.RACK_LEVELS[system])
    aisles = max(2, round(math.sqrt(cells / BAYS_PER_AISLE)))
    return math.ceil(cells / aisles), aisles


def station_row(n: int, bays: int, slots: int, buffer: int) -> tuple[Station, ...]:
    """``n`` stations in a row in front of aisle 0, evenly spread along the racks."""
    width_m = (bays - 1) * defaults.PITCH_M
    return tuple(
        Station(f"W{i:02d}", round((i + 0.5) * width_m / n, 3), -defaults.STATION_SETBACK_M, slots, buffer)
        for i in range(n)
    )


def robots_on_floor(n: int, bays: int, aisles: int, rng: np.random.Generator) -> tuple[Robot, ...]:
    """``n`` robots on uniformly drawn floor points of the storage grid."""
    xs = rng.integers(0, bays, size=n)
    ys = rng.integers(0, aisles, size=n)
    return tuple(
        Robot(f"R{i:03d}", float(x) * defaults.PITCH_M, float(y) * defaults.PITCH_M)
        for i, (x, y) in enumerate(zip(xs, ys))
    )


def _layout(size: InstanceSize, system: System, scale: str, rng: np.random.Generator) -> Layout:
    bays, aisles = storage_shape(size.totes, system)
    slots = int(rng.integers(SLOTS[scale][0], SLOTS[scale][1] + 1))
    buffer = int(rng.integers(BUFFER[scale][0], BUFFER[scale][1] + 1))
    stations = station_row(size.stations, bays, slots, buffer)
    return Layout(bays, aisles, defaults.RACK_LEVELS[system], defaults.PITCH_M, defaults.LEVEL_HEIGHT_M, stations)


def _totes(size, skus, weights, orders, layout: Layout, profile: OrderProfile, rng: np.random.Generator):
    low = min(profile.min_totes_per_sku, size.totes // len(skus))
    counts = low + rng.multinomial(size.totes - low * len(skus), weights)
    demand = dict.fromkeys(skus, 0)
    for order in orders:
        for line in order.lines:
            demand[line.sku] += line.qty
    n_locs = layout.bays * layout.aisles * layout.levels
    flat = rng.choice(n_locs, size=size.totes, replace=False)
    totes: list[Tote] = []
    for sku, count in zip(skus, counts):
        qty = rng.integers(profile.tote_qty[0], profile.tote_qty[1] + 1, size=int(count))
        deficit = demand[sku] - int(qty.sum())
        if deficit > 0:
            qty += math.ceil(deficit / count)
        for q in qty:
            k = int(flat[len(totes)])
            loc = (k % layout.bays, (k // layout.bays) % layout.aisles, k // (layout.bays * layout.aisles))
            totes.append(Tote(f"T{len(totes):05d}", sku, int(q), loc))
    return tuple(totes)


def _robots(size: InstanceSize, layout: Layout, rng: np.random.Generator):
    return robots_on_floor(size.robots, layout.bays, layout.aisles, rng)
