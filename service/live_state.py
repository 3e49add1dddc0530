"""The service's live state, and WMS events and decisions applied to it.

:class:`LiveState` is the simulator's :class:`~olsf.simulator.state.WarehouseState` as the
service holds it: orders join when they arrive rather than being known in advance, and
"all orders arrived" means the WMS closed the order book. Every event is checked against
the state before it changes anything (a contradiction raises :class:`Conflict` naming the
field), then applied through :mod:`olsf.simulator.transitions`, exactly as the simulator
applies it. A decision is applied as the simulator's ``apply`` does, less the physics,
which come back as events.
"""

from __future__ import annotations

from olsf.service.errors import Conflict, Invalid
from olsf.simulator import events as ev
from olsf.simulator import transitions
from olsf.simulator.domain import Decision, Instance, Order
from olsf.simulator.feasibility import InfeasibleDecision, check, describe_place
from olsf.simulator.state import (
    OrderState,
    RobotState,
    StationState,
    ToteState,
    WarehouseState,
)


class LiveState(WarehouseState):
    def __init__(self, instance: Instance, *, order_book_closed: bool = False):
        super().__init__(instance)
        self.order_book_closed = order_book_closed
        self.served: dict[str, list[OrderState]] = {}  # station -> orders served by the tote being picked
        stock: dict[str, int] = {}
        self.stocked: set[str] = set()  # SKUs held by some tote
        for tote in instance.totes:
            stock[tote.sku] = stock.get(tote.sku, 0) + tote.qty
            self.stocked.add(tote.sku)
        for order in instance.orders:  # registered orders have arrived
            for line in order.lines:
                stock[line.sku] -= line.qty
            transitions.arrive(self, order)
        self.uncommitted = stock  # SKU -> units that no known order claims yet


# ------------------------------------------------------------------ events

#: how far ahead of the warehouse's time an event (or a decision's ``now_s``) may be: a day.
#: Times are seconds since the shift began; a Unix time or milliseconds would move the clock
#: past every later event, each of which would then be refused as back in time.
MAX_AHEAD_S = 86_400.0


def check_ahead(state: WarehouseState, t: float, field: str) -> None:
    if t > state.now + MAX_AHEAD_S:
        raise Invalid(
            f"t={t:g} s is {t - state.now:g} s after the warehouse's time {state.now:g} s; a time may be at most "
            f"{MAX_AHEAD_S:.0f} s ahead (seconds since the shift began, not a Unix time or milliseconds)",
            field,
        )


def apply_event(state: LiveState, event: ev.WmsEvent, field: str) -> None:
    """Check one event against the state, then apply it; ``field`` names it in errors (``events[3]``)."""
    check_ahead(state, event.t, f"{field}.t")
    if event.t < state.now:
        raise Conflict(
            f"event at t={event.t:g} s is before the warehouse's time {state.now:g} s; events come in time order",
            f"{field}.t",
        )
    match event:
        case ev.OrderArrived():
            _arrive(state, event.order, field)
        case ev.OrderBookClosed():
            state.order_book_closed = True
        case ev.RobotDeparted():
            robot = _robot(state, event.robot, field)
            if not robot.plan:
                raise Conflict(
                    f"robot {robot.id!r} has no plan; a robot departs for a stop of its plan", f"{field}.robot"
                )
            transitions.depart(robot, event.to)
        case ev.LoadStarted() | ev.RobotWaiting() | ev.ToteLoaded():
            _load(state, event, field)
        case ev.ToteArrived() | ev.ToteStored():
            _unload(state, event, field)
        case ev.PickStarted():
            _pick_started(state, event, field)
        case ev.PicksDone():
            station = _station(state, event.station, field)
            if station.picking != event.tote:
                raise Conflict(
                    f"station {station.id!r} is picking {station.picking!r}, not {event.tote!r}", f"{field}.tote"
                )
            served = state.served.pop(station.id, [])
            transitions.finish_picking(state, station, state.totes[event.tote], served, event.t)
        case ev.RobotIdle():
            robot = _robot(state, event.robot, field)
            if robot.plan:
                raise Conflict(f"robot {robot.id!r} still has {len(robot.plan)} stops to do", f"{field}.robot")
            transitions.depart(robot, event.at)
            if robot.id not in state.idle_robots:
                transitions.become_idle(state, robot)
    state.now = event.t


def _arrive(state: LiveState, order: Order, field: str) -> None:
    if state.order_book_closed:
        raise Conflict("the order book is closed: no order arrives after order_book_closed", f"{field}.order.id")
    known = state.orders.get(order.id)
    if known is not None:
        raise Conflict(f"order {order.id!r} has arrived already (it is {known.status})", f"{field}.order.id")
    seen = set()
    for j, line in enumerate(order.lines):
        where = f"{field}.order.lines[{j}].sku"
        if line.sku in seen:
            raise Invalid(f"SKU {line.sku!r} appears twice in the order; merge the lines", where)
        seen.add(line.sku)
        if line.sku not in state.stocked:
            raise Conflict(f"SKU {line.sku!r} is stored in no tote of this warehouse", where)
        if line.qty > state.uncommitted[line.sku]:
            raise Conflict(
                f"SKU {line.sku!r}: the order needs {line.qty} units,"
                f" the stock not claimed by other orders is {state.uncommitted[line.sku]}",
                where,
            )
    for line in order.lines:
        state.uncommitted[line.sku] -= line.qty
    transitions.arrive(state, order)


def _load(state: LiveState, event, field: str) -> None:
    robot = _robot(state, event.robot, field)
    tote = _tote(state, event.tote, field)
    stop = robot.plan[0] if robot.plan else None
    if stop is None or stop.action != "load" or stop.tote != tote.id:
        raise Conflict(
            f"robot {robot.id!r}'s next stop is {_show_stop(stop)}, not a load of {tote.id!r}", f"{field}.tote"
        )
    at_station = isinstance(stop.place, str)
    if at_station and (tote.where != "station" or tote.station != stop.place):
        raise Conflict(f"tote {tote.id!r} is {_show_tote(tote)}, not at station {stop.place!r}", f"{field}.tote")
    if not at_station and tote.where != "storage":
        raise Conflict(f"tote {tote.id!r} is {_show_tote(tote)}, not in storage", f"{field}.tote")
    busy_at_picker = tote.status in ("queued", "picking")
    if isinstance(event, ev.RobotWaiting):
        if not (at_station and busy_at_picker):
            raise Conflict(
                f"tote {tote.id!r} is {tote.status}: a robot waits only for a tote the picker still has",
                f"{field}.tote",
            )
        assert isinstance(stop.place, str)  # at_station
        transitions.wait_for_picker(state, stop.place, tote.id, robot.id)
        return
    if busy_at_picker:
        raise Conflict(
            f"tote {tote.id!r} is {tote.status} at station {tote.station!r}: it cannot be loaded yet", f"{field}.tote"
        )
    if isinstance(event, ev.LoadStarted):
        transitions.start_load(tote)
    else:
        transitions.finish_stop(state, robot)


def _unload(state: LiveState, event, field: str) -> None:
    robot = _robot(state, event.robot, field)
    tote = _tote(state, event.tote, field)
    stop = robot.plan[0] if robot.plan else None
    if stop is None or stop.action != "unload" or stop.tote != tote.id or tote.id not in robot.onboard:
        raise Conflict(
            f"robot {robot.id!r}'s next stop is {_show_stop(stop)}, not an unload of {tote.id!r}", f"{field}.tote"
        )
    if isinstance(event, ev.ToteArrived) and stop.place != event.station:
        raise Conflict(
            f"tote {tote.id!r} goes to {describe_place(stop.place)}, not station {event.station!r}", f"{field}.station"
        )
    if isinstance(event, ev.ToteStored) and isinstance(stop.place, str):
        raise Conflict(f"tote {tote.id!r} goes to station {stop.place!r}, not to storage", f"{field}.tote")
    transitions.finish_stop(state, robot)


def _pick_started(state: LiveState, event: ev.PickStarted, field: str) -> None:
    station = _station(state, event.station, field)
    tote = _tote(state, event.tote, field)
    if station.picking is not None:
        raise Conflict(f"station {station.id!r} is still picking tote {station.picking!r}", f"{field}.station")
    if not station.queue or station.queue[0] != tote.id:
        head = station.queue[0] if station.queue else None
        raise Conflict(
            f"tote {tote.id!r} is not at the head of station {station.id!r}'s queue (the head is {head!r})",
            f"{field}.tote",
        )
    left = tote.qty
    orders = []
    for j, p in enumerate(event.picks):
        order = state.orders.get(p.order)
        where = f"{field}.picks[{j}]"
        if order is None or order.status != "open" or order.station != station.id:
            raise Conflict(f"order {p.order!r} is not open at station {station.id!r}", f"{where}.order")
        if order in orders:
            raise Conflict(f"order {p.order!r} is picked twice from one tote", f"{where}.order")
        if p.qty > order.remaining.get(tote.sku, 0):
            raise Conflict(
                f"order {p.order!r} needs {order.remaining.get(tote.sku, 0)} units of SKU {tote.sku!r}, not {p.qty}",
                f"{where}.qty",
            )
        if p.qty > left:
            raise Conflict(f"tote {tote.id!r} holds {left} units left, the picks take more", f"{where}.qty")
        left -= p.qty
        orders.append(order)
    transitions.present_head(state, station)
    for order, p in zip(orders, event.picks):
        transitions.pick(state, station, tote, order, p.qty)
    state.served[station.id] = orders


def _robot(state: WarehouseState, robot_id: str, field: str) -> RobotState:
    robot = state.robots.get(robot_id)
    if robot is None:
        raise Conflict(f"robot {robot_id!r} is not in this warehouse", f"{field}.robot")
    return robot


def _tote(state: WarehouseState, tote_id: str, field: str) -> ToteState:
    tote = state.totes.get(tote_id)
    if tote is None:
        raise Conflict(f"tote {tote_id!r} is not in this warehouse", f"{field}.tote")
    return tote


def _station(state: WarehouseState, station_id: str, field: str) -> StationState:
    station = state.stations.get(station_id)
    if station is None:
        raise Conflict(f"station {station_id!r} is not in this warehouse", f"{field}.station")
    return station


def _show_tote(tote: ToteState) -> str:
    if tote.where == "station":
        return f"at station {tote.station!r} ({tote.status})"
    return "on a robot" if tote.where == "robot" else "in storage"


def _show_stop(stop) -> str:
    return (
        "nothing (it has no plan)" if stop is None else f"{stop.action} {stop.tote!r} at {describe_place(stop.place)}"
    )


# ------------------------------------------------------------------ decisions


def apply_decision(state: LiveState, decision: Decision, *, checked: bool = False) -> None:
    """Check the decision whole (unless the caller just did), then apply its reservations as
    the simulator does.

    Raises :class:`~olsf.simulator.feasibility.InfeasibleDecision` and changes nothing if it breaks a rule.
    """
    if not checked:
        check(state, decision)
    for op in decision.open_orders:
        transitions.open_order(state, op, state.now)
    for move in decision.tote_moves:
        transitions.reserve(state, move)
    for plan in decision.robot_plans:
        transitions.give_plan(state, plan)


__all__ = ["InfeasibleDecision", "LiveState", "apply_decision", "apply_event"]
