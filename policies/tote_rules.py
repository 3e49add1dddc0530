"""Tote-choice rules that R³ and G³ share: which stored tote to fetch, where a leaving one goes."""

from __future__ import annotations

from olsf.simulator.domain import STORAGE, Point
from olsf.simulator.draft import DecisionDraft
from olsf.simulator.physics import manhattan_m
from olsf.simulator.state import ToteState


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
            if (
                station.id != tote.station
                and draft.buffer_room(station) > 0
                and draft.uncovered(station).get(tote.sku, 0) > 0
            ):
                return station.id
    return STORAGE
