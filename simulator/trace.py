"""The trace (``olsf-trace/1``, docs/problem.md section 7): its event kinds and its one writer.

Two things make traces: the simulator (``recorder.py``, for ``olsf simulate --trace``) and
the service's live view (``service/live_view.py``, from a warehouse's log). Both build the
typed events below and keep them in :class:`Events`, in the order the format puts them;
the simulator's file is written by :func:`lines`, and the viewer (``viewer/replay.py``)
reads a file back through :func:`event_from_json`, so a field a writer leaves out or
misspells fails where it is read, not as a blank on the page.

Each event's JSON keys come in the order of its fields (``type`` first), with the value
types the simulator gives them, so the same run gives the same bytes. The events are
slotted dataclasses, not frozen ones: the simulator builds one per robot action and pick,
and a frozen dataclass is five times slower to build (about 2.8 µs against 0.5 µs, as
fast as the dict it replaced); nothing changes an event once built.
"""

from __future__ import annotations

import bisect
import json
import math
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, fields
from typing import Any, ClassVar, Literal

from olsf.simulator.domain import Loc, Point

TRACE_FORMAT = "olsf-trace/1"


class TraceError(ValueError):
    """A trace that is not ``olsf-trace/1``: the message says where."""


@dataclass(slots=True)
class _OrderAtStation:
    """What happened to an order at a station at one time: the two order events' fields."""

    type: ClassVar[str]
    t: float
    order: str
    station: str

    @property
    def start(self) -> float:
        return self.t

    def to_json(self) -> dict[str, Any]:
        return {"type": self.type, "t": self.t, "order": self.order, "station": self.station}


@dataclass(slots=True)
class OrderOpen(_OrderAtStation):
    """An order opened at a station (a decision's)."""

    type: ClassVar[str] = "order_open"


@dataclass(slots=True)
class Travel:
    """A robot's trip from one floor point to the next (JSON ``from``, ``to``: ``[x_m, y_m]``)."""

    type: ClassVar[str] = "travel"
    robot: str
    t_start: float
    t_end: float
    origin: Point
    to: Point

    @property
    def start(self) -> float:
        return self.t_start

    def to_json(self) -> dict[str, Any]:
        return {
            "type": self.type,
            "robot": self.robot,
            "t_start": self.t_start,
            "t_end": self.t_end,
            "from": list(self.origin),
            "to": list(self.to),
        }


@dataclass(slots=True)
class Handle:
    """A tote loaded onto a robot or unloaded from it, at a station or a storage location."""

    type: Literal["load", "unload"]
    robot: str
    tote: str
    t_start: float
    t_end: float
    place: str | Loc  # a station's id, or a storage location (JSON ``station`` or ``loc``)

    @property
    def start(self) -> float:
        return self.t_start

    @property
    def station(self) -> str | None:
        return self.place if isinstance(self.place, str) else None

    def to_json(self) -> dict[str, Any]:
        where = {"station": self.place} if isinstance(self.place, str) else {"loc": list(self.place)}
        return {
            "type": self.type,
            "robot": self.robot,
            "tote": self.tote,
            "t_start": self.t_start,
            "t_end": self.t_end,
            **where,
        }


@dataclass(slots=True)
class Pick:
    """Units of one SKU picked from a tote for one order (the first of a tote's picks
    includes its presentation)."""

    type: ClassVar[str] = "pick"
    station: str
    tote: str
    order: str
    sku: str
    qty: int
    t_start: float
    t_end: float

    @property
    def start(self) -> float:
        return self.t_start

    def to_json(self) -> dict[str, Any]:
        return {
            "type": self.type,
            "station": self.station,
            "tote": self.tote,
            "order": self.order,
            "sku": self.sku,
            "qty": self.qty,
            "t_start": self.t_start,
            "t_end": self.t_end,
        }


@dataclass(slots=True)
class OrderDone(_OrderAtStation):
    """An order's last unit picked."""

    type: ClassVar[str] = "order_done"


TraceEvent = OrderOpen | Travel | Handle | Pick | OrderDone


class Events:
    """A trace's events in the format's order: by start time, ties in the order they were
    added. Kept in that order as they come (most come near the end), so that reading them,
    as the live view does every few seconds, sorts nothing."""

    def __init__(self) -> None:
        self._keyed: list[tuple[float, int, TraceEvent]] = []

    def add(self, event: TraceEvent) -> None:
        bisect.insort(self._keyed, (event.start, len(self._keyed), event))

    def __len__(self) -> int:
        return len(self._keyed)

    def in_order(self) -> list[TraceEvent]:
        return [event for _, _, event in self._keyed]


def header(instance: dict[str, Any], policy: str, seed: int | None = None) -> dict[str, Any]:
    """The trace's first line: the whole instance (``instance_io.to_json``), the policy and the run's seed."""
    out = {"format": TRACE_FORMAT, "instance": instance, "policy": policy}
    return out if seed is None else {**out, "seed": seed}


def lines(head: dict[str, Any], events: Iterable[TraceEvent], summary: Mapping[str, Any]) -> Iterator[str]:
    """The trace as JSON Lines, compact: the header, the events, the summary."""
    yield json.dumps(head, separators=(",", ":"))
    for event in events:
        yield json.dumps(event.to_json(), separators=(",", ":"))
    yield json.dumps({"type": "summary", **summary}, separators=(",", ":"))


# ------------------------------------------------------------------ reading

_KINDS: dict[str, Any] = {"order_open": OrderOpen, "travel": Travel, "pick": Pick, "order_done": OrderDone}
_NUMBERS = frozenset({"t", "t_start", "t_end"})
_IDS = frozenset({"robot", "tote", "order", "station", "sku"})


def _finite(value: Any) -> bool:
    """A JSON number the page can draw (no bool, NaN or infinity: they are no JSON numbers)."""
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def event_from_json(record: Any, where: str) -> TraceEvent:
    """The event a trace line holds; :class:`TraceError` naming ``where`` and the field if it
    is not one of the format's."""
    if not isinstance(record, dict):
        raise TraceError(f"{where}: an event must be a JSON object")
    kind = record.get("type")
    if kind in ("load", "unload"):
        place_key = "station" if "station" in record else "loc"
        values = _values(record, ("robot", "tote", "t_start", "t_end", place_key), where)
        place = values[place_key]
        if place_key == "loc":
            if not (isinstance(place, list) and len(place) == 3 and all(isinstance(v, int) for v in place)):
                raise TraceError(f"{where}: loc must be [x, y, z] integers")
            place = (place[0], place[1], place[2])
        return Handle(kind, values["robot"], values["tote"], values["t_start"], values["t_end"], place)
    if kind not in _KINDS:
        raise TraceError(f"{where}: unknown event type {kind!r}")
    cls = _KINDS[kind]
    names = [f.name for f in fields(cls)]
    keys = ["from" if n == "origin" else n for n in names]
    values = _values(record, keys, where)
    if cls is Travel:
        for key in ("from", "to"):
            point = values[key]
            if not (isinstance(point, list) and len(point) == 2 and all(_finite(v) for v in point)):
                raise TraceError(f"{where}: {key} must be [x_m, y_m], two finite numbers")
            values[key] = (point[0], point[1])
    return cls(*(values[k] for k in keys))


def _values(record: dict[str, Any], keys: Iterable[str], where: str) -> dict[str, Any]:
    out = {}
    for key in keys:
        if key not in record:
            raise TraceError(f"{where}: a {record['type']} event needs {key}")
        value = record[key]
        if key in _NUMBERS and not _finite(value):
            raise TraceError(f"{where}: {key} must be a number, a finite one")
        if key in _IDS and not isinstance(value, str):
            raise TraceError(f"{where}: {key} must be a string (an id)")
        out[key] = value
    return out
