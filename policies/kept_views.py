"""What the tote stage derives from the state, kept from epoch to epoch.

A station's buffer room and uncovered demand, the open orders needing each SKU, its demands
in the order the tote stage serves them and its totes ready to leave change only when something happens
at that station: an order opened or finished there, a tote arriving, leaving, picked or
emptied. The simulator's transitions count those in ``StationState.version``, so a view
built at one version stays right until the next, and an epoch rebuilds only the stations
whose version moved (on a shift, one or two of the dozens an event touches) or that its
own draft changes (orders it opens there, totes it sends). Likewise a SKU's stored totes
(``state.stock_version``) and the active pool's demand (a pending order's lines never
change). On top of the views, the tote stage keeps its answers (:class:`KeptAnswers`): a
station's valued demands, the tote a chooser that answers from the demand alone picked for
each (asked again only when the gap or the SKU's stored totes moved, or a spare tote of the
SKU is about) and the task it made, and the moves home of the station's leaving totes; an
epoch of a long shift then asks about the few demands that changed, not all of them.
Reading what is kept is the same as deriving it afresh; in the debug mode
(``OLSF_CHECK_VIEWS=1`` in the environment) every answer is derived afresh too and a
difference raises :class:`StaleView`, for the tests.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, NamedTuple

from olsf.simulator.draft import DecisionDraft
from olsf.simulator.state import OrderState, StationState, ToteState, WarehouseState

if TYPE_CHECKING:
    from olsf.policies.pipeline import ScoredMove

CHECK_ENV = "OLSF_CHECK_VIEWS"


def checking() -> bool:
    """Whether what policies keep between epochs is checked against a rebuild (the debug mode)."""
    return os.environ.get(CHECK_ENV) == "1"


class StaleView(AssertionError):
    """What was kept differs from what is derived afresh: a transition did not count a change."""


class StationView:
    """One station's answers for the epoch's draft; each derived when first asked."""

    __slots__ = ("_leaving", "_needs", "_open_counts", "_room", "_uncovered", "check", "station", "version")

    def __init__(self, station: StationState, check: bool = False):
        self.station, self.version, self.check = station, station.version, check
        self._uncovered: dict[str, int] | None = None
        self._open_counts: dict[str, int] | None = None
        self._needs: list[tuple[str, int]] | None = None
        self._leaving: list[ToteState] | None = None
        self._room: int | None = None

    def room(self, draft: DecisionDraft) -> int:
        """``draft.buffer_room(station)``."""
        if self._room is None:
            self._room = draft.buffer_room(self.station)
        elif self.check and self._room != draft.buffer_room(self.station):
            raise StaleView(f"station {self.station.id}: kept room {self._room} != {draft.buffer_room(self.station)}")
        return self._room

    def uncovered(self, draft: DecisionDraft) -> dict[str, int]:
        """``draft.uncovered(station)``."""
        if self._uncovered is None:
            self._uncovered = draft.uncovered(self.station)
        elif self.check:
            self._same("uncovered", self._uncovered, draft.uncovered(self.station))
        return self._uncovered

    def open_counts(self, draft: DecisionDraft) -> dict[str, int]:
        """SKU -> open orders at the station (the draft's included) that still need it."""
        if self._open_counts is None:
            self._open_counts = open_counts(draft, self.station)
        if self.check:  # as a dict: the kept count's order is the order SKUs were first needed in
            fresh = counted_afresh(draft, self.station)
            if self._open_counts != fresh:
                raise StaleView(f"station {self.station.id}: kept open counts {self._open_counts!r} != {fresh!r}")
        return self._open_counts

    def needs(self, draft: DecisionDraft) -> list[tuple[str, int]]:
        """The uncovered (SKU, gap) demands, those most open orders need first (then by SKU)."""
        if self._needs is None:
            self._needs = ranked_needs(self.uncovered(draft), self.open_counts(draft))
        elif self.check:
            fresh = ranked_needs(draft.uncovered(self.station), counted_afresh(draft, self.station))
            self._same("needs", self._needs, fresh)
        return self._needs

    def leaving(self, draft: DecisionDraft) -> list[ToteState]:
        """``draft.leaving_candidates(station)``."""
        if self._leaving is None:
            self._leaving = draft.leaving_candidates(self.station)
        elif self.check:
            self._same("leaving totes", self._leaving, draft.leaving_candidates(self.station))
        return self._leaving

    def _same(self, what: str, kept, fresh) -> None:
        if (list(kept.items()) != list(fresh.items())) if isinstance(kept, dict) else kept != fresh:
            raise StaleView(f"station {self.station.id} at version {self.version}: kept {what} {kept!r} != {fresh!r}")


@dataclass
class StationViews:
    """The stations' views for one live state (another state: all rebuilt)."""

    check: bool = field(default_factory=checking)
    _state: WarehouseState | None = field(default=None, init=False, repr=False)
    _views: dict[str, StationView] = field(default_factory=dict, init=False, repr=False)

    def of(self, draft: DecisionDraft) -> list[StationView]:
        """A view per station, in station order, current for ``draft``: kept where neither a
        transition nor the draft changed the station since it was built, else new (and kept
        only where the draft does not change the station)."""
        if draft.state is not self._state:
            self._state, self._views = draft.state, {}
        views, out = self._views, []
        for station in draft.state.stations.values():
            if draft.changes(station):
                out.append(StationView(station))
                continue
            view = views.get(station.id)
            if view is None or view.version != station.version:
                view = views[station.id] = StationView(station, self.check)
            out.append(view)
        return out


class StoredTotes:
    """SKU -> its stored totes that no move holds, as ``draft.available`` lists them, kept
    while the SKU's stored totes stay (``state.stock_version``) and the draft reserves none."""

    def __init__(self, check: bool = False) -> None:
        self.check = check
        self._state: WarehouseState | None = None
        self._kept: dict[str, tuple[int, tuple[str, ...]]] = {}

    def of(self, draft: DecisionDraft, sku: str) -> tuple[str, ...]:
        if draft.reserved:
            return tuple(draft.available(sku))
        state = draft.state
        if state is not self._state:
            self._state, self._kept = state, {}
        version = state.stock_version[sku]
        kept = self._kept.get(sku)
        if kept is None or kept[0] != version:
            kept = self._kept[sku] = (version, tuple(state.available[sku]))
        elif self.check and kept[1] != tuple(draft.available(sku)):
            raise StaleView(f"stored totes of {sku}: kept {kept[1]!r} != {tuple(draft.available(sku))!r}")
        return kept[1]


class KeptPick(NamedTuple):
    """A tote chooser's answer to one station's demand for a SKU with no spare tote of it
    anywhere, and what it was an answer to."""

    gap: int
    version: int  # the SKU's ``stock_version``: its stored totes, as they were
    tote: ToteState | None  # the answer: a stored tote of the SKU, or none
    f_batch: float
    task: ScoredMove | None  # the tote's move to the station, at ``f_batch``


class StationAnswers:
    """What the tote stage derived at one station, kept while its view stays (the same view
    object: the station's version did not move and no draft changed it).

    ``asked``: the station's demands as the stage serves them, ``(SKU, gap, f_batch)``, kept
    with the pool demand's version they were valued at. ``picks``: SKU -> the answer to the
    demand, kept on past the view (``earlier`` for the next view of the station), since an
    answer names everything it depends on; ``returns``: tote -> its move home, for the view's
    totes ready to leave (their place and the station's room are the view's)."""

    __slots__ = ("asked", "earlier", "picks", "pool_version", "returns", "view")

    def __init__(self, view: StationView, earlier: dict[str, KeptPick]):
        self.view, self.earlier = view, earlier
        self.asked: list[tuple[str, int, float]] | None = None
        self.pool_version = -1
        self.picks: dict[str, KeptPick] = {}
        self.returns: dict[str, ScoredMove] = {}


class KeptAnswers:
    """Station id -> its :class:`StationAnswers`, for one live state (another state: all forgotten)."""

    def __init__(self, check: bool = False) -> None:
        self.check = check
        self._state: WarehouseState | None = None
        self._at: dict[str, StationAnswers] = {}

    def at(self, state: WarehouseState, view: StationView) -> StationAnswers:
        if state is not self._state:
            self._state, self._at = state, {}
        kept = self._at.get(view.station.id)
        if kept is None or kept.view is not view:
            kept = self._at[view.station.id] = StationAnswers(view, kept.picks if kept is not None else {})
        return kept


class PoolDemand:
    """SKU -> orders of the active pool that need it, after the order stage, kept from epoch
    to epoch: the pool moves by the few orders opened, arrived or pushed back in line since,
    and a pending order's lines never change."""

    def __init__(self, check: bool = False) -> None:
        self.check = check
        self._state: WarehouseState | None = None
        self._skus: dict[str, tuple[str, ...]] = {}  # pool order -> the SKUs it counts for
        self._counts: dict[str, int] = {}
        self._pool: list[OrderState] = []  # the pool counted last
        self.version = (
            0  # counts the updates that changed the counts (what derives from them stays right while it stays)
        )

    def update(self, state: WarehouseState, pool: list[OrderState]) -> dict[str, int]:
        """The counts for ``pool`` (read only: the next epoch updates them in place)."""
        if state is not self._state:
            self._state, self._skus, self._counts, self._pool = state, {}, {}, []
            self.version += 1
        skus, counts = self._skus, self._counts
        if pool == self._pool and not self.check:  # the same orders (most epochs): nothing to count
            return counts
        if pool != self._pool:  # (other orders with the same counts count as a change: safe)
            self.version += 1
        self._pool = list(pool)
        now = {order.id: order for order in pool}
        for oid in [oid for oid in skus if oid not in now]:
            for sku in skus.pop(oid):
                if counts[sku] == 1:
                    del counts[sku]
                else:
                    counts[sku] -= 1
        for oid, order in now.items():
            if oid not in skus:
                skus[oid] = tuple(order.remaining)
                for sku in skus[oid]:
                    counts[sku] = counts.get(sku, 0) + 1
        if self.check:
            fresh: dict[str, int] = {}
            for order in pool:
                for sku in order.remaining:
                    fresh[sku] = fresh.get(sku, 0) + 1
            if fresh != counts:
                raise StaleView(f"pool demand: kept {counts!r} != {fresh!r}")
        return counts


def open_counts(draft: DecisionDraft, station: StationState) -> dict[str, int]:
    """SKU -> open orders at ``station`` (the draft's included) that still need it: the
    count the transitions keep (``station.open_skus``, read only), plus the draft's orders."""
    opened = [op.order for op in draft.open_orders if op.station == station.id] if draft.changes(station) else []
    if not opened:
        return station.open_skus
    counts = dict(station.open_skus)
    for oid in opened:
        for sku, units in draft.state.orders[oid].remaining.items():
            if units > 0:
                counts[sku] = counts.get(sku, 0) + 1
    return counts


def counted_afresh(draft: DecisionDraft, station: StationState) -> dict[str, int]:
    """:func:`open_counts` from the orders themselves (the debug mode's check)."""
    counts: dict[str, int] = {}
    orders = draft.state.orders
    for oid in list(station.open_orders) + [op.order for op in draft.open_orders if op.station == station.id]:
        for sku, units in orders[oid].remaining.items():
            if units > 0:
                counts[sku] = counts.get(sku, 0) + 1
    return counts


def ranked_needs(uncovered: dict[str, int], counts: dict[str, int]) -> list[tuple[str, int]]:
    """Most open orders first, then by SKU (a total order: no gap is ever compared)."""
    return [(sku, gap) for _, sku, gap in sorted([(-counts.get(sku, 0), sku, gap) for sku, gap in uncovered.items()])]
