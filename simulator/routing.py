"""Turning a robot's set of tote moves into an ordered, capacity-feasible list of stops.

Greedy nearest-next stop: from where the robot is, go to the closest stop that may come
next (an unload of a tote on board, or a load while there is room), unloads first on ties.
For one move it is the obvious load-then-unload; for a multi-tote robot it collects totes
on the way and drops returns after deliveries.
"""

from __future__ import annotations

from olsf.simulator.domain import Loc, Point, RobotSpec, Stop, ToteMove
from olsf.simulator.draft import DecisionDraft
from olsf.simulator.physics import handle_station_s, handle_storage_s, travel_s
from olsf.simulator.state import WarehouseState


def place_time_s(state: WarehouseState, place: str | Loc) -> float:
    model = state.instance.robot_model
    return handle_station_s(model) if isinstance(place, str) else handle_storage_s(model, state.instance.layout, place)


def build_route(state: WarehouseState, start: Point, moves: list[ToteMove]) -> tuple[list[Stop], float]:
    """Stops for ``moves`` from ``start``, and the estimated time to carry them out."""
    model: RobotSpec = state.instance.robot_model
    loads = []
    for move in moves:
        origin, dest = state.move_endpoints(move)
        loads.append((move.tote, origin, state.point_of(origin), dest, state.point_of(dest)))
    onboard: list[tuple[str, str | Loc, Point]] = []
    stops: list[Stop] = []
    pos, total = start, 0.0
    while loads or onboard:
        best: tuple[float, int, int] | None = None
        for k, (_tote, _dest, point) in enumerate(onboard):
            t = travel_s(model, pos, point)
            if best is None or t < best[0]:
                best = (t, 0, k)
        if len(onboard) < model.capacity:
            for k, (_, _, point, _, _) in enumerate(loads):
                t = travel_s(model, pos, point)
                if best is None or t < best[0]:
                    best = (t, 1, k)
        assert best is not None  # something is on board, or there is room for a load
        t, is_load, k = best
        if is_load:
            tote, origin, point, dest, dest_point = loads.pop(k)
            stops.append(Stop("load", tote, origin))
            onboard.append((tote, dest, dest_point))
            place = origin
        else:
            tote, place, point = onboard.pop(k)
            stops.append(Stop("unload", tote, place))
        total += t + place_time_s(state, place)
        pos = point
    return stops, total


def plan_route(draft: DecisionDraft, robot_id: str, tote_ids: list[str]) -> None:
    """Give ``robot_id`` a route over the waiting moves of ``tote_ids``."""
    robot = draft.state.robots[robot_id]
    stops, _ = build_route(draft.state, robot.pos, [draft.waiting_moves[t] for t in tote_ids])
    draft.plan(robot_id, stops)
