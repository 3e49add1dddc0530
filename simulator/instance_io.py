"""Instance JSON (``olsf-instance/1``, docs/problem.md section 7): write, read and validate.

``from_json`` is the one validator of the format: ``read`` runs it on files, and the
service on every registration, REST or gRPC. It rejects an unknown format version, a
missing, mistyped or out-of-bounds field (the format's table of fields,
:mod:`instance_schema`) and every inconsistency a simulator could trip on later, with an
:class:`InstanceError` naming the field by its JSON path (``totes[3].qty``). Unknown extra
fields are ignored.
"""

from __future__ import annotations

import json
from collections import Counter
from dataclasses import asdict
from pathlib import Path
from typing import Any

from olsf.simulator import instance_schema
from olsf.simulator.domain import (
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
from olsf.simulator.instance_schema import FORMAT, InstanceError

__all__ = ["FORMAT", "InstanceError", "from_json", "read", "to_json", "write"]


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


def from_json(data: Any, *, format_optional: bool = False) -> Instance:
    """The instance ``data`` holds, checked against the format's one table of fields
    (:mod:`instance_schema`), then against the rules between them. A file must name its
    version; a service request (``format_optional``) may leave it out, its endpoint's
    version saying which one it is."""
    if not isinstance(data, dict):
        raise InstanceError("instance", "must be a JSON object")
    fmt = data.get("format", FORMAT if format_optional else None)
    if fmt != FORMAT:
        shown = repr(fmt) if len(repr(fmt)) <= 80 else repr(fmt)[:77] + "..."  # a hostile value is not echoed whole
        raise InstanceError("format", f"unknown format version {shown} (this reader reads {FORMAT!r})")
    data = instance_schema.check(data)

    lay = data["layout"]
    _unique_ids(lay["stations"], "layout.stations")
    layout = Layout(
        lay["bays"],
        lay["aisles"],
        lay["levels"],
        lay["pitch_m"],
        lay["level_height_m"],
        tuple(Station(s["id"], s["x_m"], s["y_m"], s["slots"], s["buffer"]) for s in lay["stations"]),
    )
    rm, sm = data["robot_model"], data["station_model"]
    robot_model = RobotSpec(
        rm["capacity"], rm["v_floor_mps"], rm["v_vertical_mps"], rm["t_handle_s"], rm["congestion_kappa"]
    )
    station_model = StationSpec(sm["t_present_s"], sm["t_pick_unit_s"])

    _unique_ids(data["robots"], "robots")
    robots = tuple(Robot(r["id"], r["x_m"], r["y_m"]) for r in data["robots"])
    skus = tuple(_unique_ids(data["skus"], "skus"))
    known_skus = set(skus)

    _unique_ids(data["totes"], "totes")
    totes = []
    held: dict[tuple[int, int, int], str] = {}
    bounds = (layout.bays, layout.aisles, layout.levels)
    for i, t in enumerate(data["totes"]):
        p = f"totes[{i}]"
        if t["sku"] not in known_skus:
            raise InstanceError(f"{p}.sku", f"unknown SKU {t['sku']!r} (not in skus)")
        x, y, z = loc = tuple(t["loc"])
        if not all(0 <= v < b for v, b in zip(loc, bounds)):
            raise InstanceError(
                f"{p}.loc",
                f"{list(loc)} is outside the layout (bays {bounds[0]}, aisles {bounds[1]}, levels {bounds[2]})",
            )
        if loc in held:
            raise InstanceError(f"{p}.loc", f"location {list(loc)} already holds tote {held[loc]!r}")
        held[loc] = t["id"]
        totes.append(Tote(t["id"], t["sku"], t["qty"], (x, y, z)))

    _unique_ids(data["orders"], "orders")
    stock: Counter[str] = Counter()
    for tote in totes:
        stock[tote.sku] += tote.qty
    demand: Counter = Counter()
    orders = []
    for i, o in enumerate(data["orders"]):
        lines: list[OrderLine] = []
        for j, line in enumerate(o["lines"]):
            lp, sku = f"orders[{i}].lines[{j}]", line["sku"]
            if sku not in known_skus:
                raise InstanceError(f"{lp}.sku", f"unknown SKU {sku!r} (not in skus)")
            if sku not in stock:
                raise InstanceError(f"{lp}.sku", f"SKU {sku!r} is stored in no tote")
            if any(prev.sku == sku for prev in lines):
                raise InstanceError(f"{lp}.sku", f"SKU {sku!r} appears twice in the order; merge the lines")
            demand[sku] += line["qty"]
            lines.append(OrderLine(sku, line["qty"]))
        orders.append(Order(o["id"], o["arrival_s"], o["priority"], tuple(lines)))
    for sku in skus:
        if demand[sku] > stock[sku]:
            raise InstanceError(
                "orders", f"demand for SKU {sku!r} ({demand[sku]} units) exceeds its stock ({stock[sku]} units)"
            )
    return Instance(
        data["name"],
        data["system"],
        data["seed"],
        layout,
        robot_model,
        station_model,
        robots,
        skus,
        tuple(totes),
        tuple(orders),
    )


def _unique_ids(items: list[dict[str, Any]], path: str) -> list[str]:
    ids = [item["id"] for item in items]
    first: dict[str, int] = {}
    for i, item_id in enumerate(ids):
        if item_id in first:
            raise InstanceError(f"{path}[{i}].id", f"duplicate id {item_id!r} (also {path}[{first[item_id]}])")
        first[item_id] = i
    return ids
