"""What the tote stage derives from each station, kept from epoch to epoch.

A station's uncovered demand, the open orders needing each SKU, its demands in the order
the tote stage serves them and its totes ready to leave change only when something happens
at that station: an order opened or finished there, a tote arriving, leaving, picked or
emptied. The simulator's transitions count those in ``StationState.version``, so a view
built at one version stays right until the next, and an epoch rebuilds only the stations
whose version moved (on a shift, one or two of the dozens an event touches) or that its
own draft changes (orders it opens there, totes it sends). Reading a view is the same as
deriving it afresh; ``check=True`` (or ``OLSF_CHECK_VIEWS=1`` in the environment) derives
every answer afresh too and raises on any difference, for the tests.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

from olsf.simulator.draft import DecisionDraft
from olsf.simulator.state import StationState, ToteState, WarehouseState

CHECK_ENV = "OLSF_CHECK_VIEWS"


def checking() -> bool:
    """Whether what policies keep between epochs is checked against a rebuild (the debug mode)."""
    return os.environ.get(CHECK_ENV) == "1"


class StaleView(AssertionError):
    """A kept view differs from the one derived afresh: a transition did not count a change."""


@dataclass(slots=True)
class _View:
    version: int
    uncovered: dict[str, int] | None = None
    open_counts: dict[str, int] | None = None
    needs: list[tuple[str, int]] | None = None
    leaving: list[ToteState] | None = None


@dataclass
class StationViews:
    """Per-station answers of the tote stage for one live state (another state: all rebuilt)."""

    check: bool = field(default_factory=checking)
    _state: WarehouseState | None = None
    _views: dict[str, _View] = field(default_factory=dict)

    def clear(self) -> None:
        self._state, self._views = None, {}

    def uncovered(self, draft: DecisionDraft, station: StationState) -> dict[str, int]:
        """``draft.uncovered(station)``."""
        view = self._view(draft, station)
        if view is None:
            return draft.uncovered(station)
        if view.uncovered is None:
            view.uncovered = draft.uncovered(station)
        return self._checked(view.uncovered, draft.uncovered(station) if self.check else None, station, "uncovered")

    def open_counts(self, draft: DecisionDraft, station: StationState) -> dict[str, int]:
        """SKU -> open orders at ``station`` (the draft's included) that still need it."""
        view = self._view(draft, station)
        if view is None:
            return open_counts(draft, station)
        if view.open_counts is None:
            view.open_counts = open_counts(draft, station)
        return self._checked(view.open_counts, open_counts(draft, station) if self.check else None, station, "counts")

    def needs(self, draft: DecisionDraft, station: StationState) -> list[tuple[str, int]]:
        """The uncovered (SKU, gap) demands, those most open orders need first (then by SKU)."""
        view = self._view(draft, station)
        if view is None:
            return ranked_needs(self.uncovered(draft, station), self.open_counts(draft, station))
        if view.needs is None:
            view.needs = ranked_needs(self.uncovered(draft, station), self.open_counts(draft, station))
        fresh = ranked_needs(draft.uncovered(station), open_counts(draft, station)) if self.check else None
        return self._checked(view.needs, fresh, station, "needs")

    def leaving(self, draft: DecisionDraft, station: StationState) -> list[ToteState]:
        """``draft.leaving_candidates(station)``."""
        view = self._view(draft, station)
        if view is None:
            return draft.leaving_candidates(station)
        if view.leaving is None:
            view.leaving = draft.leaving_candidates(station)
        fresh = draft.leaving_candidates(station) if self.check else None
        return self._checked(view.leaving, fresh, station, "leaving")

    def _view(self, draft: DecisionDraft, station: StationState) -> _View | None:
        """The station's kept view, current for its version; None where the draft changes it."""
        if draft.state is not self._state:
            self._state, self._views = draft.state, {}
        if draft.changes(station):
            return None
        view = self._views.get(station.id)
        if view is None or view.version != station.version:
            view = self._views[station.id] = _View(station.version)
        return view

    @staticmethod
    def _checked(kept, fresh, station: StationState, what: str):
        if fresh is not None:
            same = list(kept.items()) == list(fresh.items()) if isinstance(kept, dict) else kept == fresh
            if not same:
                raise StaleView(f"station {station.id} at version {station.version}: kept {what} {kept!r} != {fresh!r}")
        return kept


def open_counts(draft: DecisionDraft, station: StationState) -> dict[str, int]:
    """SKU -> open orders at ``station`` (the draft's included) that still need it."""
    counts: dict[str, int] = {}
    orders = draft.state.orders
    ids = list(station.open_orders) + [op.order for op in draft.open_orders if op.station == station.id]
    for oid in ids:
        for sku, units in orders[oid].remaining.items():
            if units > 0:
                counts[sku] = counts.get(sku, 0) + 1
    return counts


def ranked_needs(uncovered: dict[str, int], counts: dict[str, int]) -> list[tuple[str, int]]:
    return sorted(uncovered.items(), key=lambda kv: (-counts.get(kv[0], 0), kv[0]))
