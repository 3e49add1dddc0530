"""Instances from a user's own data: a WMS's order history and stock as CSV files.

``orders.csv``: one row per order line, as WMS exports them; columns ``order_id,sku,qty``,
optionally ``arrival_s`` (seconds from the start of the shift) or ``arrival`` (an ISO 8601
timestamp; the earliest is t = 0) and ``priority`` (an integer, higher first). Lines of one
order share its arrival and priority (the first line's); a SKU twice in an order adds up.

``stock.csv`` (optional): ``tote_id,sku,qty``, optionally ``bay,aisle,level`` (a storage
location; otherwise drawn). Without it, stock is made to cover the demand: per SKU, totes
of the profile's units per tote until the SKU's demand is covered, plus one.

The layout is sized to the totes as the generator sizes its own (``--layout auto``) or
given as ``BAYSxAISLES``; robots (the system's model) start on drawn floor points; stations
sit in a row in front of the racks. Every problem in a file is a :class:`SiteDataError`
naming the file, line and column.
"""

from __future__ import annotations

import csv
import math
import re
from datetime import datetime
from pathlib import Path

import numpy as np

from olsf.simulator import defaults
from olsf.simulator.domain import SYSTEMS, Instance, Layout, Order, OrderLine, System, Tote
from olsf.simulator.instances import BUFFER, SLOTS, robots_on_floor, station_row, storage_shape
from olsf.simulator.profiles import profile_named


class SiteDataError(ValueError):
    """A problem in a user's file: ``where`` is ``file:line`` (and the column)."""

    def __init__(self, path: Path | str, line: int | None, column: str | None, message: str):
        where = f"{path}" + (f":{line}" if line is not None else "") + (f", column {column}" if column else "")
        super().__init__(f"{where}: {message}")


def _rows(path: Path, required: tuple[str, ...]):
    """(line number, row) of a CSV file whose header has ``required``."""
    if not path.is_file():
        raise SiteDataError(path, None, None, "no such file")
    with open(path, newline="", encoding="utf-8-sig") as fh:
        reader = csv.DictReader(fh)
        header = [h.strip() for h in (reader.fieldnames or [])]
        missing = [c for c in required if c not in header]
        if missing:
            raise SiteDataError(path, 1, missing[0], f"missing column {missing[0]!r} (the header has {header})")
        reader.fieldnames = header
        for row in reader:
            yield reader.line_num, {k: (v or "").strip() for k, v in row.items() if k is not None}


def _int(path: Path, line: int, column: str, text: str, *, low: int) -> int:
    try:
        value = float(text)
    except ValueError:
        raise SiteDataError(path, line, column, f"{text!r} is not a number") from None
    if not value.is_integer():
        raise SiteDataError(path, line, column, f"{text!r} is not a whole number")
    if value < low:
        raise SiteDataError(path, line, column, f"{text} is below {low}")
    return int(value)


def _arrival(path: Path, line: int, row: dict[str, str]) -> float | datetime | None:
    if row.get("arrival_s"):
        try:
            value = float(row["arrival_s"])
        except ValueError:
            raise SiteDataError(path, line, "arrival_s", f"{row['arrival_s']!r} is not a number of seconds") from None
        if not math.isfinite(value) or value < 0:
            raise SiteDataError(path, line, "arrival_s", f"{row['arrival_s']} is not a time >= 0 s")
        return value
    if row.get("arrival"):
        try:
            return datetime.fromisoformat(row["arrival"].replace("Z", "+00:00"))
        except ValueError:
            raise SiteDataError(path, line, "arrival", f"{row['arrival']!r} is not an ISO 8601 timestamp") from None
    return None


def read_orders(path: Path) -> tuple[list[Order], dict[str, tuple[int, int]]]:
    """The orders, and per SKU (total units, the line where each SKU's demand last grew)."""
    lines: dict[str, dict[str, int]] = {}
    first: dict[str, tuple[float | datetime | None, int]] = {}
    demand: dict[str, tuple[int, int]] = {}
    for line, row in _rows(path, ("order_id", "sku", "qty")):
        oid, sku = row["order_id"], row["sku"]
        for column in ("order_id", "sku"):
            if not row[column]:
                raise SiteDataError(path, line, column, "empty")
        qty = _int(path, line, "qty", row["qty"], low=1)
        if oid not in first:
            priority = _int(path, line, "priority", row["priority"], low=-1000) if row.get("priority") else 0
            first[oid] = (_arrival(path, line, row), priority)
        lines.setdefault(oid, {})
        lines[oid][sku] = lines[oid].get(sku, 0) + qty
        demand[sku] = (demand.get(sku, (0, line))[0] + qty, line)
    if not lines:
        raise SiteDataError(path, None, None, "no order lines")
    kinds = {type(a) for a, _ in first.values() if a is not None}
    if len(kinds) > 1:
        raise SiteDataError(path, None, "arrival", "mixes arrival_s and ISO timestamps")
    stamps = [a for a, _ in first.values() if isinstance(a, datetime)]
    if stamps and any((s.tzinfo is None) != (stamps[0].tzinfo is None) for s in stamps):
        raise SiteDataError(path, None, "arrival", "mixes timestamps with and without a time zone")
    t0 = min(stamps) if stamps else None
    orders = []
    for oid, skus in lines.items():
        arrival, priority = first[oid]
        if isinstance(arrival, datetime):
            assert t0 is not None  # the first of ``stamps``, which holds every timestamp
            t = (arrival - t0).total_seconds()
        else:
            t = arrival or 0.0
        orders.append(Order(oid, round(t, 3), priority, tuple(OrderLine(s, q) for s, q in sorted(skus.items()))))
    orders.sort(key=lambda o: (o.arrival_s, o.id))
    return orders, demand


def read_stock(path: Path) -> list[tuple[int, str, str, int, tuple[int, int, int] | None]]:
    """(line, tote_id, sku, qty, location or None) per stock row."""
    out: list[tuple[int, str, str, int, tuple[int, int, int] | None]] = []
    seen: dict[str, int] = {}
    for line, row in _rows(path, ("tote_id", "sku", "qty")):
        tid, sku = row["tote_id"], row["sku"]
        for column in ("tote_id", "sku"):
            if not row[column]:
                raise SiteDataError(path, line, column, "empty")
        if tid in seen:
            raise SiteDataError(path, line, "tote_id", f"duplicate tote {tid!r} (first on line {seen[tid]})")
        seen[tid] = line
        qty = _int(path, line, "qty", row["qty"], low=0)
        loc: tuple[int, int, int] | None = None
        if any(row.get(c) for c in ("bay", "aisle", "level")):
            bay, aisle, level = (_int(path, line, c, row.get(c, ""), low=0) for c in ("bay", "aisle", "level"))
            loc = (bay, aisle, level)
        out.append((line, tid, sku, qty, loc))
    if not out:
        raise SiteDataError(path, None, None, "no totes")
    return out


def parse_layout(spec: str) -> tuple[int, int] | None:
    if spec == "auto":
        return None
    m = re.fullmatch(r"(\d+)x(\d+)", spec)
    if not m or min(int(m.group(1)), int(m.group(2))) < 1:
        raise ValueError(f"--layout {spec!r}: give auto or BAYSxAISLES (say 40x12)")
    return int(m.group(1)), int(m.group(2))


def build_site(
    orders_csv: str | Path,
    *,
    system: System,
    robots: int,
    stations: int,
    stock_csv: str | Path | None = None,
    layout: str = "auto",
    profile: str = "default",
    seed: int = 0,
    name: str = "site",
) -> Instance:
    """The instance of a user's site (module docstring); ``seed`` draws what the files leave open."""
    if system not in SYSTEMS:
        raise ValueError(f"unknown system {system!r}; known: {', '.join(SYSTEMS)}")
    if robots < 1 or stations < 1:
        raise ValueError("--robots and --stations must be at least 1")
    shape = parse_layout(layout)
    prof = profile_named(profile)
    rng = np.random.default_rng([seed, 7_001])
    orders_path = Path(orders_csv)
    orders, demand = read_orders(orders_path)

    stock: list[tuple[int | None, str, str, int, tuple[int, int, int] | None]] = []  # line, tote, sku, qty, loc
    if stock_csv is not None:
        stock_path = Path(stock_csv)
        rows = read_stock(stock_path)
        held: dict[str, int] = {}
        for _, _, sku, qty, _ in rows:
            held[sku] = held.get(sku, 0) + qty
        for sku, (units, line) in demand.items():
            if sku not in held:
                raise SiteDataError(orders_path, line, "sku", f"unknown SKU {sku!r}: no tote in {stock_path} holds it")
            if units > held[sku]:
                raise SiteDataError(
                    orders_path, line, "qty", f"demand for {sku!r} ({units} units) is above its stock ({held[sku]})"
                )
        stock.extend(rows)
    else:
        low, high = prof.tote_qty
        for sku in sorted(demand):
            units, covered = demand[sku][0], 0
            while covered <= units:  # covers the demand, and one tote more
                qty = int(rng.integers(low, high + 1))
                stock.append((None, f"T{len(stock):06d}", sku, qty, None))
                covered += qty

    levels = defaults.RACK_LEVELS[system]
    bays, aisles = storage_shape(len(stock), system) if shape is None else shape
    given = [loc for *_, loc in stock if loc is not None]
    seen_loc: dict[tuple[int, int, int], int] = {}
    for at, tid, _, _, loc in stock:
        if loc is None:
            continue
        assert stock_csv is not None and at is not None  # only the stock file's lines place totes
        if loc[0] >= bays or loc[1] >= aisles or loc[2] >= levels:
            raise SiteDataError(
                stock_csv, at, "bay", f"tote {tid!r} at {loc} is outside the {bays}x{aisles}x{levels} racks"
            )
        if loc in seen_loc:
            raise SiteDataError(stock_csv, at, "bay", f"location {loc} is taken by the tote on line {seen_loc[loc]}")
        seen_loc[loc] = at
    n_locs = bays * aisles * levels
    if len(stock) > n_locs:
        raise ValueError(f"{len(stock)} totes do not fit {bays}x{aisles}x{levels} storage locations: a larger --layout")
    taken = {loc[0] + bays * (loc[1] + aisles * loc[2]) for loc in given}
    free = np.array([k for k in range(n_locs) if k not in taken])
    drawn = iter(rng.choice(free, size=len(stock) - len(given), replace=False).tolist())
    totes = []
    for _, tid, sku, qty, loc in stock:
        if loc is None:
            k = next(drawn)
            loc = (k % bays, (k // bays) % aisles, k // (bays * aisles))
        totes.append(Tote(tid, sku, qty, loc))

    slots, buffer = sum(SLOTS["L"]) // 2, sum(BUFFER["L"]) // 2  # the L sets' middle
    station_list = station_row(stations, bays, slots, buffer)
    robot_list = robots_on_floor(robots, bays, aisles, rng)
    skus = tuple(sorted({t.sku for t in totes} | set(demand)))
    return Instance(
        name=name,
        system=system,
        seed=seed,
        layout=Layout(bays, aisles, levels, defaults.PITCH_M, defaults.LEVEL_HEIGHT_M, station_list),
        robot_model=defaults.ROBOT_SPECS[system],
        station_model=defaults.STATION_SPEC,
        robots=robot_list,
        skus=skus,
        totes=tuple(totes),
        orders=tuple(orders),
    )
