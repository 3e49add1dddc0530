"""The feasibility check: a decision is applied whole or rejected with the rule it breaks.

Rules (the ``rule`` of :class:`InfeasibleDecision`):

order_unknown, order_not_pending, order_twice    an opened order must be pending, once
station_unknown, station_slots                    ... at a known station with a free slot
tote_unknown, tote_twice, tote_reserved           a move takes a known tote that no other
                                                  move or robot holds
move_dest                                         to a known station other than where it
                                                  is, or to storage from a station
station_buffer                                    buffer room is reserved when a tote is
                                                  sent, so an unload never waits
robot_unknown, robot_twice, robot_busy            a plan goes to a known idle robot, once
plan_empty                                        ... and has stops
stop_task                                         every stop's tote has a move that no
                                                  robot carries out yet
stop_place                                        loads where the tote is, unloads at the
                                                  move's destination (home for storage)
stop_sequence                                     each tote: one load, then one unload
robot_capacity                                    never more than capacity on board
"""

from __future__ import annotations

from olsf.simulator.domain import STORAGE, Decision
from olsf.simulator.state import WarehouseState


class InfeasibleDecision(ValueError):
    def __init__(self, rule: str, message: str):
        super().__init__(f"infeasible decision, rule {rule}: {message}")
        self.rule = rule


def check(state: WarehouseState, decision: Decision) -> None:
    _check_orders(state, decision)
    new_moves = _check_moves(state, decision)
    _check_plans(state, decision, new_moves)


def _check_orders(state: WarehouseState, decision: Decision) -> None:
    seen: set[str] = set()
    opening: dict[str, int] = {}
    for op in decision.open_orders:
        order = state.orders.get(op.order)
        if order is None:
            raise InfeasibleDecision("order_unknown", f"order {op.order!r} does not exist")
        if op.order in seen:
            raise InfeasibleDecision("order_twice", f"order {op.order!r} is opened twice")
        seen.add(op.order)
        if order.status != "pending":
            raise InfeasibleDecision("order_not_pending", f"order {op.order!r} is {order.status}, not pending")
        station = state.stations.get(op.station)
        if station is None:
            raise InfeasibleDecision("station_unknown", f"station {op.station!r} does not exist")
        opening[op.station] = opening.get(op.station, 0) + 1
        if opening[op.station] > station.free_slots:
            raise InfeasibleDecision(
                "station_slots",
                f"station {op.station!r} has {station.free_slots} free slots, decision opens {opening[op.station]}",
            )


def _check_moves(state: WarehouseState, decision: Decision) -> dict:
    new_moves = {}
    inbound: dict[str, int] = {}
    for move in decision.tote_moves:
        tote = state.totes.get(move.tote)
        if tote is None:
            raise InfeasibleDecision("tote_unknown", f"tote {move.tote!r} does not exist")
        if move.tote in new_moves:
            raise InfeasibleDecision("tote_twice", f"tote {move.tote!r} is moved twice")
        if tote.move is not None or tote.where == "robot":
            raise InfeasibleDecision(
                "tote_reserved", f"tote {move.tote!r} already has a move to {tote.move.dest if tote.move else '?'}"
            )
        if move.dest == STORAGE:
            if tote.where == "storage":
                raise InfeasibleDecision("move_dest", f"tote {move.tote!r} is already in storage")
        else:
            station = state.stations.get(move.dest)
            if station is None:
                raise InfeasibleDecision("move_dest", f"destination {move.dest!r} is neither a station nor {STORAGE!r}")
            if tote.station == move.dest:
                raise InfeasibleDecision("move_dest", f"tote {move.tote!r} is already at station {move.dest!r}")
            inbound[move.dest] = inbound.get(move.dest, 0) + 1
            if inbound[move.dest] > station.buffer_room:
                raise InfeasibleDecision(
                    "station_buffer",
                    f"station {move.dest!r} has room for {station.buffer_room} more totes,"
                    f" decision sends {inbound[move.dest]}",
                )
        new_moves[move.tote] = move
    return new_moves


def _check_plans(state: WarehouseState, decision: Decision, new_moves: dict) -> None:
    planned_robots: set[str] = set()
    claimed: set[str] = set()
    capacity = state.instance.robot_model.capacity
    for plan in decision.robot_plans:
        robot = state.robots.get(plan.robot)
        if robot is None:
            raise InfeasibleDecision("robot_unknown", f"robot {plan.robot!r} does not exist")
        if plan.robot in planned_robots:
            raise InfeasibleDecision("robot_twice", f"robot {plan.robot!r} gets two plans")
        planned_robots.add(plan.robot)
        if not robot.idle:
            raise InfeasibleDecision("robot_busy", f"robot {plan.robot!r} is still carrying out a plan")
        if not plan.stops:
            raise InfeasibleDecision("plan_empty", f"plan for robot {plan.robot!r} has no stops")
        onboard: set[str] = set()
        done: set[str] = set()
        for k, stop in enumerate(plan.stops):
            where = f"robot {plan.robot!r} stop {k} ({stop.action} {stop.tote!r})"
            move = new_moves.get(stop.tote) or state.unassigned.get(stop.tote)
            if move is None:
                raise InfeasibleDecision("stop_task", f"{where}: the tote has no move waiting for a robot")
            origin, dest = state.move_endpoints(move)
            if stop.action == "load":
                if stop.tote in onboard or stop.tote in done:
                    raise InfeasibleDecision("stop_sequence", f"{where}: the tote is loaded twice")
                if stop.tote in claimed:
                    raise InfeasibleDecision("stop_task", f"{where}: another plan carries this tote")
                if _place(stop.place) != _place(origin):
                    raise InfeasibleDecision(
                        "stop_place",
                        f"{where}: the tote is at {describe_place(origin)}, not {describe_place(stop.place)}",
                    )
                onboard.add(stop.tote)
                if len(onboard) > capacity:
                    raise InfeasibleDecision(
                        "robot_capacity", f"{where}: {len(onboard)} totes on board > capacity {capacity}"
                    )
            elif stop.action == "unload":
                if stop.tote not in onboard:
                    raise InfeasibleDecision("stop_sequence", f"{where}: the tote is not on board")
                if _place(stop.place) != _place(dest):
                    raise InfeasibleDecision(
                        "stop_place",
                        f"{where}: the move goes to {describe_place(dest)}, not {describe_place(stop.place)}",
                    )
                onboard.discard(stop.tote)
                done.add(stop.tote)
            else:
                raise InfeasibleDecision("stop_sequence", f"{where}: action must be 'load' or 'unload'")
        if onboard:
            raise InfeasibleDecision(
                "stop_sequence", f"robot {plan.robot!r} ends its plan with {sorted(onboard)} on board"
            )
        claimed |= done


def _place(place) -> str | tuple:
    return place if isinstance(place, str) else tuple(place)


def describe_place(place) -> str:
    """A station id or storage location as messages name it."""
    return f"station {place!r}" if isinstance(place, str) else f"storage {list(place)}"
