"""Instance JSON (``olsf-instance/1``, docs/problem.md section 7): write, read and validate.

A reader rejects an unknown format version, a missing or mistyped field and every
inconsistency a simulator could trip on later, with an :class:`InstanceError` naming the
field by its JSON path (``totes[3].qty``). Unknown extra fields are ignored.
"""

from __future__ import annotations

import json
from collections import Counter
from dataclasses import asdict
from pathlib import Path
from typing import Any

from olsf.simulator.domain import (
    SYSTEMS,
    Instance,
    Layout,
    Order,
    OrderLine,
    Robot,
    RobotSpec,
    Station,
    StationSpec,
    Tote,
)

FORMAT = "olsf-instance/1"


class InstanceError(ValueError):
    """A bad instance file: ``field`` is the JSON path of the offending value."""

    def __init__(self, field: str, message: str):
        super().__init__(f"{field}: {message}")
        self.field = field


def to_json(instance: Instance) -> dict[str, Any]:
    layout = asdict(instance.layout)
    layout["stations"] = [asdict(s) for s in instance.layout.stations]
    return {
        "format": FORMAT,
        "name": instance.name,
        "system": instance.system,
        "seed": instance.seed,
        "layout": layout,
        "robot_model": asdict(instance.robot_model),
        "station_model": asdict(instance.station_model),
        "robots": [asdict(r) for r in instance.robots],
        "skus": [{"id": s} for s in instance.skus],
        "totes": [{"id": t.id, "sku": t.sku, "qty": t.qty, "loc": list(t.loc)} for t in instance.totes],
        "orders": [
            {
                "id": o.id,
                "arrival_s": o.arrival_s,
                "priority": o.priority,
                "lines": [{"sku": line.sku, "qty": line.qty} for line in o.lines],
            }
            for o in instance.orders
        ],
    }


def write(instance: Instance, path: str | Path) -> None:
    Path(path).write_text(json.dumps(to_json(instance), separators=(",", ":")) + "\n")


def read(path: str | Path) -> Instance:
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise InstanceError("file", f"cannot read {path}: {exc.strerror}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InstanceError("file", f"not valid JSON (line {exc.lineno}, column {exc.colno}): {exc.msg}") from None
    return from_json(data)


# ------------------------------------------------------------------ parsing


def _field(obj: Any, key: str, path: str, kind: type | tuple[type, ...]) -> Any:
    if not isinstance(obj, dict):
        raise InstanceError(path or "instance", "must be a JSON object")
    where = f"{path}.{key}" if path else key
    if key not in obj:
        raise InstanceError(where, "missing required field")
    value = obj[key]
    # bool is an int in Python; a JSON true is never a valid number here.
    if isinstance(value, bool) and bool not in (kind if isinstance(kind, tuple) else (kind,)):
        raise InstanceError(where, f"must be {_kind_name(kind)}, got a boolean")
    if not isinstance(value, kind):
        raise InstanceError(where, f"must be {_kind_name(kind)}, got {type(value).__name__}")
    return value


def _kind_name(kind) -> str:
    kinds = kind if isinstance(kind, tuple) else (kind,)
    names = {int: "an integer", float: "a number", str: "a string", list: "a list", dict: "an object"}
    return " or ".join(names.get(k, k.__name__) for k in kinds if not (k is int and float in kinds))


def _number(obj, key, path, *, minimum: float | None = None, strict: bool = False) -> float:
    value = float(_field(obj, key, path, (int, float)))
    where = f"{path}.{key}" if path else key
    if minimum is not None and (value <= minimum if strict else value < minimum):
        raise InstanceError(where, f"must be {'>' if strict else '>='} {minimum:g}, got {value:g}")
    return value


def _int(obj, key, path, *, minimum: int | None = None) -> int:
    value = _field(obj, key, path, int)
    if minimum is not None and value < minimum:
        raise InstanceError(f"{path}.{key}" if path else key, f"must be >= {minimum}, got {value}")
    return value


def _list(obj, key, path, *, nonempty: bool = True) -> list:
    value = _field(obj, key, path, list)
    if nonempty and not value:
        raise InstanceError(f"{path}.{key}" if path else key, "must not be empty")
    return value


def _unique_ids(items: list, path: str) -> list[str]:
    ids = [_field(item, "id", f"{path}[{i}]", str) for i, item in enumerate(items)]
    first: dict[str, int] = {}
    for i, item_id in enumerate(ids):
        if item_id in first:
            raise InstanceError(f"{path}[{i}].id", f"duplicate id {item_id!r} (also {path}[{first[item_id]}])")
        first[item_id] = i
    return ids


def from_json(data: Any) -> Instance:
    if not isinstance(data, dict):
        raise InstanceError("instance", "must be a JSON object")
    fmt = data.get("format")
    if fmt != FORMAT:
        raise InstanceError("format", f"unknown format version {fmt!r} (this reader reads {FORMAT!r})")
    name = _field(data, "name", "", str)
    system = _field(data, "system", "", str)
    if system not in SYSTEMS:
        raise InstanceError("system", f"unknown system {system!r}; known: {', '.join(SYSTEMS)}")
    seed = _int(data, "seed", "")

    lay = _field(data, "layout", "", dict)
    raw_stations = _list(lay, "stations", "layout")
    _unique_ids(raw_stations, "layout.stations")
    stations = tuple(
        Station(
            id=st["id"],
            x_m=_number(st, "x_m", p),
            y_m=_number(st, "y_m", p),
            slots=_int(st, "slots", p, minimum=1),
            buffer=_int(st, "buffer", p, minimum=1),
        )
        for i, st in enumerate(raw_stations)
        for p in [f"layout.stations[{i}]"]
    )
    layout = Layout(
        bays=_int(lay, "bays", "layout", minimum=1),
        aisles=_int(lay, "aisles", "layout", minimum=1),
        levels=_int(lay, "levels", "layout", minimum=1),
        pitch_m=_number(lay, "pitch_m", "layout", minimum=0, strict=True),
        level_height_m=_number(lay, "level_height_m", "layout", minimum=0),
        stations=stations,
    )

    rm = _field(data, "robot_model", "", dict)
    robot_model = RobotSpec(
        capacity=_int(rm, "capacity", "robot_model", minimum=1),
        v_floor_mps=_number(rm, "v_floor_mps", "robot_model", minimum=0, strict=True),
        v_vertical_mps=_number(rm, "v_vertical_mps", "robot_model", minimum=0, strict=True),
        t_handle_s=_number(rm, "t_handle_s", "robot_model", minimum=0),
        congestion_kappa=_number(rm, "congestion_kappa", "robot_model", minimum=0) if "congestion_kappa" in rm else 0.0,
    )
    sm = _field(data, "station_model", "", dict)
    station_model = StationSpec(
        t_present_s=_number(sm, "t_present_s", "station_model", minimum=0),
        t_pick_unit_s=_number(sm, "t_pick_unit_s", "station_model", minimum=0),
    )

    raw_robots = _list(data, "robots", "")
    _unique_ids(raw_robots, "robots")
    robots = tuple(
        Robot(r["id"], _number(r, "x_m", f"robots[{i}]"), _number(r, "y_m", f"robots[{i}]"))
        for i, r in enumerate(raw_robots)
    )

    raw_skus = _list(data, "skus", "")
    skus = tuple(_unique_ids(raw_skus, "skus"))
    known_skus = set(skus)

    raw_totes = _list(data, "totes", "")
    _unique_ids(raw_totes, "totes")
    totes = []
    held: dict[tuple[int, int, int], str] = {}
    for i, t in enumerate(raw_totes):
        p = f"totes[{i}]"
        sku = _field(t, "sku", p, str)
        if sku not in known_skus:
            raise InstanceError(f"{p}.sku", f"unknown SKU {sku!r} (not in skus)")
        qty = _int(t, "qty", p)
        if qty < 0:
            raise InstanceError(f"{p}.qty", f"must not be negative, got {qty}")
        loc = _loc(t, p, layout)
        if loc in held:
            raise InstanceError(f"{p}.loc", f"location {list(loc)} already holds tote {held[loc]!r}")
        held[loc] = t["id"]
        totes.append(Tote(t["id"], sku, qty, loc))

    raw_orders = _list(data, "orders", "", nonempty=False)
    _unique_ids(raw_orders, "orders")
    stock: Counter[str] = Counter()
    for tote in totes:
        stock[tote.sku] += tote.qty
    demand: Counter = Counter()
    orders = []
    for i, o in enumerate(raw_orders):
        p = f"orders[{i}]"
        arrival = _number(o, "arrival_s", p, minimum=0)
        priority = _int(o, "priority", p)
        raw_lines = _list(o, "lines", p)
        lines: list[OrderLine] = []
        for j, line in enumerate(raw_lines):
            lp = f"{p}.lines[{j}]"
            sku = _field(line, "sku", lp, str)
            if sku not in known_skus:
                raise InstanceError(f"{lp}.sku", f"unknown SKU {sku!r} (not in skus)")
            if sku not in stock:
                raise InstanceError(f"{lp}.sku", f"SKU {sku!r} is stored in no tote")
            if any(prev.sku == sku for prev in lines):
                raise InstanceError(f"{lp}.sku", f"SKU {sku!r} appears twice in the order; merge the lines")
            qty = _int(line, "qty", lp)
            if qty <= 0:
                raise InstanceError(f"{lp}.qty", f"must be > 0, got {qty}")
            demand[sku] += qty
            lines.append(OrderLine(sku, qty))
        orders.append(Order(o["id"], arrival, priority, tuple(lines)))
    for sku in skus:
        if demand[sku] > stock[sku]:
            raise InstanceError(
                "orders", f"demand for SKU {sku!r} ({demand[sku]} units) exceeds its stock ({stock[sku]} units)"
            )

    return Instance(name, system, seed, layout, robot_model, station_model, robots, skus, tuple(totes), tuple(orders))


def _loc(tote: dict, path: str, layout: Layout) -> tuple[int, int, int]:
    loc = _field(tote, "loc", path, list)
    if len(loc) != 3 or not all(isinstance(v, int) and not isinstance(v, bool) for v in loc):
        raise InstanceError(f"{path}.loc", f"must be [x, y, z] integers, got {loc}")
    x, y, z = loc
    bounds = (layout.bays, layout.aisles, layout.levels)
    if not all(0 <= v < b for v, b in zip(loc, bounds)):
        raise InstanceError(
            f"{path}.loc", f"{loc} is outside the layout (bays {bounds[0]}, aisles {bounds[1]}, levels {bounds[2]})"
        )
    return (x, y, z)
