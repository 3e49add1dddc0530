"""How each thing that happens changes the warehouse state, written once.

The simulator calls these as its events fire (:mod:`olsf.simulator.simulation`); the decision
service calls them as a WMS reports the same events (:mod:`olsf.simulator.events`). They only
mutate the state: timing, statistics and the trace stay with the simulator. Preconditions
are the caller's: the simulator meets them by construction, the service checks them first.
"""

from __future__ import annotations

import bisect
from collections import deque

from olsf.simulator.domain import STORAGE, Order, OrderOpen, Point, RobotPlan, Stop, ToteMove
from olsf.simulator.state import OrderState, RobotState, StationState, ToteState, WarehouseState, fcfs_key

# ------------------------------------------------------------------ orders


def arrive(state: WarehouseState, arrived: Order) -> None:
    """``arrived`` joins the state (it holds no order before its arrival) and waits in line."""
    order = state.orders[arrived.id] = OrderState(arrived)
    order.status = "pending"
    state.orders_arrived += 1
    state.pending[arrived.id] = order
    state.arrivals.append(arrived.id)
    bisect.insort(state.pending_line, fcfs_key(order))


def open_order(state: WarehouseState, op: OrderOpen, now: float) -> StationState:
    """Open a pending order; an idle tote still at the station rejoins the queue if it needs it."""
    order = state.pending.pop(op.order)
    key = fcfs_key(order)
    line = state.pending_line
    del line[bisect.bisect_left(line, key)]  # it is there: every pending order is
    station = state.stations[op.station]
    order.status, order.station, order.opened_s = "open", op.station, now
    station.open_orders.append(order.id)
    station.version += 1
    state.slots_free -= 1
    for sku, qty in order.remaining.items():
        station.need[sku] = station.need.get(sku, 0) + qty
        if qty > 0:
            station.open_skus[sku] = station.open_skus.get(sku, 0) + 1
    for tid in station.present:  # a tote still here serves orders opened later
        requeue_if_needed(station, state.totes[tid])
    return station


# ------------------------------------------------------------------ decisions


def reserve(state: WarehouseState, move: ToteMove) -> None:
    tote = state.totes[move.tote]
    tote.move = move
    if tote.where == "storage":
        state.fetches_under_way += 1
        state.available[tote.sku].pop(tote.id, None)  # an empty tote is never listed
        state.stock_version[tote.sku] += 1
    elif tote.where == "station":
        assert tote.station is not None  # set while where == "station"
        state.stations[tote.station].version += 1  # it no longer supplies the station
    if move.dest != STORAGE:
        dest = state.stations[move.dest]
        dest.inbound.add(tote.id)
        dest.version += 1
    state.unassigned[tote.id] = move


def give_plan(state: WarehouseState, plan: RobotPlan) -> RobotState:
    robot = state.robots[plan.robot]
    robot.plan = deque(plan.stops)
    for stop in plan.stops:
        if stop.action == "load":
            state.totes[stop.tote].robot = robot.id
            state.unassigned.pop(stop.tote)
    del state.idle_robots[robot.id]
    return robot


# ------------------------------------------------------------------ robots


def depart(robot: RobotState, target: Point) -> None:
    robot.pos = target


def start_load(tote: ToteState) -> None:
    tote.status = "loading"


def wait_for_picker(state: WarehouseState, station_id: str, tote_id: str, robot_id: str) -> None:
    state.stations[station_id].waiting[tote_id] = robot_id  # resumes when picking ends


def finish_stop(state: WarehouseState, robot: RobotState) -> tuple[Stop, ToteState, str | None]:
    """The robot's head stop is done: returns it, its tote and the journey it completed, if any
    (``retrieval``, ``transfer`` or ``return``)."""
    stop = robot.plan.popleft()
    tote = state.totes[stop.tote]
    journey = None
    if stop.action == "load":
        if tote.where == "station":
            assert tote.station is not None  # set while where == "station"
            station = state.stations[tote.station]
            station.present.remove(tote.id)
            station.version += 1
            tote.loaded_from = tote.station
        else:
            tote.loaded_from = STORAGE
            state.fetches_under_way -= 1
            state.totes_away += 1
        tote.where, tote.station, tote.status = "robot", None, "carried"
        robot.onboard.append(tote.id)
        return stop, tote, None
    robot.onboard.remove(tote.id)
    tote.move, tote.robot = None, None
    if isinstance(stop.place, str):
        station = state.stations[stop.place]
        station.inbound.discard(tote.id)
        station.present.append(tote.id)
        station.version += 1
        tote.where, tote.station, tote.status = "station", station.id, "queued"
        station.queue.append(tote.id)
        journey = "retrieval" if tote.loaded_from == STORAGE else "transfer"
    else:
        tote.where, tote.status = "storage", "stored"
        if tote.qty > 0:  # empty totes would pile up in the lists over a shift
            state.available[tote.sku][tote.id] = None
            state.stock_version[tote.sku] += 1
        state.totes_away -= 1
        journey = "return"
    tote.loaded_from = None
    return stop, tote, journey


def become_idle(state: WarehouseState, robot: RobotState) -> None:
    state.idle_robots[robot.id] = None


# ------------------------------------------------------------------ stations


def requeue_if_needed(station: StationState, tote: ToteState) -> None:
    if tote.status == "idle" and tote.qty > 0 and station.need.get(tote.sku, 0) > 0:
        tote.status = "queued"
        station.queue.append(tote.id)


def present_head(state: WarehouseState, station: StationState) -> ToteState:
    """The picker takes the head tote of the queue (the caller knows it is free and the queue is not empty)."""
    tote = state.totes[station.queue.popleft()]
    tote.status = "picking"
    station.picking = tote.id
    station.version += 1
    return tote


def due_picks(state: WarehouseState, station: StationState, tote: ToteState) -> list[tuple[OrderState, int]]:
    """What the picker takes from the tote: every open order's unmet demand for its SKU, in opening order."""
    picks = []
    left = tote.qty
    for oid in station.open_orders:
        if left == 0:
            break
        order = state.orders[oid]
        qty = min(left, order.remaining.get(tote.sku, 0))
        if qty > 0:
            picks.append((order, qty))
            left -= qty
    return picks


def pick(state: WarehouseState, station: StationState, tote: ToteState, order: OrderState, qty: int) -> None:
    tote.qty -= qty
    order.remaining[tote.sku] -= qty
    station.version += 1
    if tote.move is not None and tote.move.dest != STORAGE:
        # a tote picked here while bound for another station (reserved, then queued again by
        # an order opened here) supplies that station with fewer units now
        state.stations[tote.move.dest].version += 1
    if qty and order.remaining[tote.sku] == 0:  # the order needs no more of it (a pick of 0 changes nothing)
        if station.open_skus[tote.sku] == 1:
            del station.open_skus[tote.sku]
        else:
            station.open_skus[tote.sku] -= 1
    left = station.need[tote.sku] - qty
    if left:
        station.need[tote.sku] = left
    else:  # a long shift touches thousands of SKUs at a station: keep only those still needed
        del station.need[tote.sku]


def finish_picking(
    state: WarehouseState, station: StationState, tote: ToteState, served: list[OrderState], now: float
) -> tuple[list[OrderState], str | None]:
    """The picker is done with the tote: returns the orders it completed and the robot that
    waited to load the tote, if any (it may load now)."""
    station.picking = None
    tote.status = "idle"
    station.version += 1
    done = []
    for order in served:
        if order.status == "open" and not any(order.remaining.values()):
            order.status, order.done_s = "done", now
            station.open_orders.remove(order.id)
            state.orders_done += 1
            state.slots_free += 1
            done.append(order)
    requeue_if_needed(station, tote)
    robot_id = station.waiting.pop(tote.id, None) if tote.status == "idle" else None
    return done, robot_id
