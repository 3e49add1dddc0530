"""The live warehouse state: what a policy sees at a decision epoch.

The simulator mutates it (see :mod:`olsf.simulator.simulation`); policies, the feasibility check
and the feature module only read it. The queries here (free slots, buffer room, uncovered
demand, totes ready to leave) are the shared vocabulary of every policy, so that all of
them mean the same thing by "an order's demand is covered".
"""

from __future__ import annotations

import dataclasses
from collections import deque
from functools import cached_property
from typing import Literal

from olsf.simulator.domain import STORAGE, Instance, Loc, Order, Point, Stop, ToteMove
from olsf.simulator.instance_stats import mean_tote_units

ToteWhere = Literal["storage", "station", "robot"]
ToteStatus = Literal["stored", "queued", "picking", "idle", "loading", "carried"]
OrderStatus = Literal["future", "pending", "open", "done"]


class ToteState:
    __slots__ = ("home", "id", "loaded_from", "move", "qty", "robot", "sku", "station", "status", "where")

    def __init__(self, id: str, sku: str, qty: int, home: Loc):
        self.id = id
        self.sku = sku
        self.qty = qty  # units left
        self.home = home
        self.where: ToteWhere = "storage"
        self.station: str | None = None  # where == "station"
        self.status: ToteStatus = "stored"
        self.move: ToteMove | None = None  # reserved by a decided, unfinished move
        self.robot: str | None = None  # robot that carries out ``move``
        self.loaded_from: str | None = None  # STORAGE or a station id, while on a robot

    @property
    def reserved(self) -> bool:
        return self.move is not None


class OrderState:
    __slots__ = ("done_s", "id", "opened_s", "order", "remaining", "station", "status")

    def __init__(self, order: Order):
        self.id = order.id
        self.order = order
        self.status: OrderStatus = "future"
        self.station: str | None = None
        self.remaining: dict[str, int] = {line.sku: line.qty for line in order.lines}
        self.opened_s: float | None = None
        self.done_s: float | None = None


class StationState:
    __slots__ = (
        "busy_s", "id", "inbound", "need", "open_orders", "open_skus", "picking", "present", "queue", "spec", "version",
        "waiting",
    )  # fmt: skip

    def __init__(self, spec):
        self.id: str = spec.id
        self.spec = spec
        self.open_orders: list[str] = []  # in the order they were opened
        self.need: dict[str, int] = {}  # SKU -> units still to pick for open orders
        self.open_skus: dict[str, int] = {}  # SKU -> open orders here that still need some of it
        self.present: list[str] = []  # totes here: queued, being picked, idle or loading
        self.queue: deque[str] = deque()  # FIFO for the picker
        self.picking: str | None = None
        self.inbound: set[str] = set()  # totes on their way here (reserved buffer room)
        self.waiting: dict[str, str] = {}  # tote -> robot waiting to load it
        self.busy_s = 0.0
        # counts the transitions that changed what the station needs or holds (its orders,
        # its totes, their units and status): a policy's per-station view is stale when it moves
        self.version = 0

    @property
    def free_slots(self) -> int:
        return self.spec.slots - len(self.open_orders)

    @property
    def buffer_room(self) -> int:
        return self.spec.buffer - len(self.present) - len(self.inbound)


class RobotState:
    __slots__ = ("busy_s", "id", "onboard", "plan", "pos", "travel_m")

    def __init__(self, id: str, pos: Point):
        self.id = id
        self.pos = pos
        self.plan: deque[Stop] = deque()
        self.onboard: list[str] = []
        self.busy_s = 0.0
        self.travel_m = 0.0

    @property
    def idle(self) -> bool:
        return not self.plan


def known_at_start(instance: Instance) -> Instance:
    """``instance`` as a policy may know it when a shift starts: without its orders, which
    come one by one as they arrive."""
    return dataclasses.replace(instance, orders=())


class WarehouseState:
    @cached_property
    def mean_tote_units(self) -> float:
        """Mean units per tote of the stock at the start: the instance's, known to every policy."""
        return mean_tote_units(self.instance)

    def __init__(self, instance: Instance):
        """``instance``: what a policy knows from the start (the layout, the stock, the robots;
        the simulator hands it :func:`known_at_start`). An order is in ``orders`` from its
        arrival on (:func:`~olsf.simulator.transitions.arrive`), never before: a policy given
        the state cannot read an order still to come (tests/test_lookahead.py)."""
        self.instance = instance
        self.now = 0.0
        self.totes: dict[str, ToteState] = {t.id: ToteState(t.id, t.sku, t.qty, t.loc) for t in instance.totes}
        self.orders: dict[str, OrderState] = {}  # the orders arrived so far
        self.order_book_closed = False  # no order arrives after those in ``orders``
        self.stations: dict[str, StationState] = {s.id: StationState(s) for s in instance.layout.stations}
        self.robots: dict[str, RobotState] = {r.id: RobotState(r.id, r.point) for r in instance.robots}
        self.pending: dict[str, OrderState] = {}  # arrived, not opened; in arrival order
        self.arrivals: list[str] = []  # every order id, in the order of arrival
        self.pending_line: list[tuple] = []  # fcfs_key of every pending order, sorted: the line they wait in
        # stored, unreserved totes with units left, by SKU
        self.available: dict[str, dict[str, None]] = {sku: {} for sku in instance.skus}
        for tote in instance.totes:
            if tote.qty > 0:
                self.available[tote.sku][tote.id] = None
        # per SKU, the changes to ``available`` so far: what a policy chose among a SKU's stored
        # totes stays right while it stays (stored totes are never picked from)
        self.stock_version: dict[str, int] = dict.fromkeys(instance.skus, 0)
        self.unassigned: dict[str, ToteMove] = {}  # decided moves no robot carries out yet
        self.idle_robots: dict[str, None] = dict.fromkeys(self.robots)
        self.slots_free = sum(s.free_slots for s in self.stations.values())  # order slots free, all stations
        self.orders_done = 0
        self.orders_arrived = 0
        self.totes_away = 0  # totes not stored (reserved-in-storage counts as stored)
        # stored totes a decided move reserved and no robot has loaded yet: the shift is not
        # over while a robot is on its way to one (a stale move after the last order finished)
        self.fetches_under_way = 0

    # ------------------------------------------------------------ queries

    @property
    def all_arrived(self) -> bool:
        """No more orders will come (the shift's order book is complete)."""
        return self.order_book_closed

    @property
    def finished(self) -> bool:
        return (
            self.order_book_closed
            and self.orders_done == len(self.orders)
            and self.totes_away == 0
            and self.fetches_under_way == 0
            and not self.unassigned
        )

    def first_pending(self, n: int) -> list[OrderState]:
        """The first ``n`` pending orders, first come first served: ``sorted(pending,
        key=fcfs_key)[:n]``, read off the line the transitions keep sorted (an arrival is
        inserted, an opened order taken out), in O(n) per decision."""
        pending = self.pending
        return [pending[key[2]] for key in self.pending_line[:n]]

    def place_of(self, tote: ToteState) -> str | Loc:
        """Where a robot loads this tote: its station, or its storage location."""
        if tote.where == "station":
            assert tote.station is not None  # set while where == "station"
            return tote.station
        return tote.home

    def point_of(self, place: str | Loc) -> Point:
        if isinstance(place, str):
            return self.stations[place].spec.point
        return self.instance.layout.floor_point(place)

    def supply(self, station: StationState, sku: str) -> int:
        """Units of ``sku`` at or on their way to ``station`` that will stay there."""
        units = 0
        for tid in station.present:
            tote = self.totes[tid]
            if tote.sku == sku and tote.move is None:
                units += tote.qty
        for tid in station.inbound:
            tote = self.totes[tid]
            if tote.sku == sku:
                units += tote.qty
        return units

    def supplies(self, station: StationState, skus) -> dict[str, int]:
        """``supply`` of each of ``skus``, in one pass over the station's totes."""
        totes = self.totes
        units: dict[str, int] = {}
        for tid in station.present:
            tote = totes[tid]
            if tote.move is None and tote.sku in skus:
                units[tote.sku] = units.get(tote.sku, 0) + tote.qty
        for tid in station.inbound:
            tote = totes[tid]
            if tote.sku in skus:
                units[tote.sku] = units.get(tote.sku, 0) + tote.qty
        return units

    def uncovered(self, station: StationState) -> dict[str, int]:
        """SKU -> units that open orders at ``station`` still need and no tote covers yet."""
        wanted = {sku: units for sku, units in station.need.items() if units > 0}
        supply = self.supplies(station, wanted) if wanted else {}
        return {sku: units - supply.get(sku, 0) for sku, units in wanted.items() if units > supply.get(sku, 0)}

    def leaving_candidates(self, station: StationState) -> list[ToteState]:
        """Idle, unreserved totes at ``station`` that no open order there needs."""
        out = []
        for tid in station.present:
            tote = self.totes[tid]
            if tote.move is None and tote.status == "idle" and (tote.qty == 0 or station.need.get(tote.sku, 0) == 0):
                out.append(tote)
        return out

    def move_endpoints(self, move: ToteMove) -> tuple[str | Loc, str | Loc]:
        tote = self.totes[move.tote]
        dest = tote.home if move.dest == STORAGE else move.dest
        return self.place_of(tote), dest


def fcfs_key(order: OrderState) -> tuple:
    """First come, first served: higher priority first, then earlier arrival, then id."""
    return (-order.order.priority, order.order.arrival_s, order.id)
