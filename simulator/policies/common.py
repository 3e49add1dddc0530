"""Small pieces the heuristic policies share."""

from __future__ import annotations

from ..draft import DecisionDraft
from ..model import STORAGE, Point
from ..physics import manhattan_m
from ..state import OrderState, StationState, ToteState
from .routing import build_route


def fcfs_key(order: OrderState) -> tuple:
    """Higher priority first, then earlier arrival, then id."""
    return (-order.order.priority, order.order.arrival_s, order.id)


def station_skus(draft: DecisionDraft, station: StationState) -> set[str]:
    """SKUs a station works with now: needed by its open orders, or on totes there or inbound."""
    state = draft.state
    skus = {sku for sku, units in station.need.items() if units > 0}
    skus.update(state.totes[t].sku for t in station.present)
    skus.update(state.totes[t].sku for t in station.inbound)
    for op in draft.open_orders:
        if op.station == station.id:
            skus.update(state.orders[op.order].remaining)
    return skus


def nearest_tote(draft: DecisionDraft, sku: str, point: Point) -> ToteState | None:
    state = draft.state
    best, best_d = None, 0.0
    for tid in draft.available(sku):
        tote = state.totes[tid]
        d = manhattan_m(point, state.point_of(tote.home))
        if best is None or d < best_d:
            best, best_d = tote, d
    return best


def largest_totes(draft: DecisionDraft, sku: str) -> list[ToteState]:
    """Stored totes of ``sku``, most units first (ties by id for determinism)."""
    state = draft.state
    return sorted((state.totes[t] for t in draft.available(sku)), key=lambda t: (-t.qty, t.id))


def return_or_transfer(draft: DecisionDraft, tote: ToteState) -> str:
    """A station whose open orders need this tote's SKU and that has room, else STORAGE."""
    if tote.qty > 0:
        for station in draft.state.stations.values():
            if station.id != tote.station and draft.buffer_room(station) > 0 and draft.uncovered(station).get(tote.sku, 0) > 0:
                return station.id
    return STORAGE


def plan(draft: DecisionDraft, robot_id: str, tote_ids: list[str]) -> None:
    """Give ``robot_id`` a route over the waiting moves of ``tote_ids``."""
    robot = draft.state.robots[robot_id]
    stops, _ = build_route(draft.state, robot.pos, [draft.waiting_moves[t] for t in tote_ids])
    draft.plan(robot_id, stops)
