"""Tote stage: choose the totes that cover the current (station, SKU) demand.

The remaining subproblem is the demand at hand (units still missing), the demands after
it, and every tote's units left. Totes of the SKU with the same units left, the same
round-trip class (``TRIP_CLASS_S`` seconds to the demand's station) and the same use so
far are merged; the ``k / 2`` that cover the gap and are nearest survive, and the fullest of
the rest up to ``k``. A chosen tote gives
``min(units left, gap)``. No action (skip the demand) is valid only when no stored tote of
the SKU has units left.

Online, a tote of the SKU that is leaving another station (or this one) is a candidate of
the second kind, a transfer: its trip is the one-way move here, and it saves a return and
a retrieval. The static stage has stored totes only.
"""

from __future__ import annotations

import copy
import math

from olsf.features.observation import NO_ACTION, Observation, build, top_k

K_DEFAULT = 16
KINDS = {1: "stored tote", 2: "transfer from a station"}
TRIP_CLASS_S = 2.0
#: f0 units / gap, f1 covers, f2 trip / nearest trip, f3 trip - nearest (s), f4 log1p(count),
#: f5 later need / units, f6 covers later need too, f7 used before, f8 units - gap;
#: context c0 gap, c1 log1p(candidates), c2 later need, c3 stock / (gap + later need)
N_FEATURES = 13
COUPLING = (1, 2)  # covering and trip: the robot work this choice hands the next stage


class ToteSubproblem:
    def __init__(
        self,
        demands: list[tuple[object, str, str, int]],
        totes: dict[str, tuple[str, int]],
        trip_s: dict[str, dict[str, float]],
        *,
        later: dict[str, int] | None = None,
        transfers: frozenset[str] = frozenset(),
    ):
        """``demands``: (bin, station, sku, units) in order; ``totes``: id -> (sku, units);
        ``trip_s``: tote -> station -> round-trip seconds (a transfer's: one way);
        ``later``: units needed after these demands (online: the waiting orders' demand);
        ``transfers``: the totes that leave a station rather than storage."""
        self.demands = demands
        self.sku = {t: s for t, (s, _) in totes.items()}
        self.qty = {t: q for t, (_, q) in totes.items()}
        self.trip_s = trip_s
        self.transfers = transfers
        self.by_sku: dict[str, list[str]] = {}
        for tid in sorted(totes):
            self.by_sku.setdefault(self.sku[tid], []).append(tid)
        self.later: dict[str, int] = dict(later or {})
        for _, _, sku, units in demands:
            self.later[sku] = self.later.get(sku, 0) + units
        self.d = -1
        self.used_any: set[str] = set(transfers)
        self.uses: list[tuple[object, str, int]] = []
        self._next_demand()

    @classmethod
    def from_input(cls, inp) -> ToteSubproblem:
        """From a static :class:`~olsf.stages.problems.ToteStageInput`."""
        demands = [(b, b[0], sku, units) for b, lines in inp.bins for sku, units in lines]
        return cls(demands, {t.id: (t.sku, t.qty) for t in inp.totes}, {t.id: t.trip_s for t in inp.totes})

    def clone(self) -> ToteSubproblem:
        twin = copy.copy(self)
        twin.qty, twin.later, twin.here, twin.used_any, twin.uses = (
            dict(self.qty),
            dict(self.later),
            set(self.here),
            set(self.used_any),
            list(self.uses),
        )
        return twin

    def _next_demand(self) -> None:
        self.d += 1
        self.here: set[str] = set()
        if self.d < len(self.demands):
            _, _, sku, units = self.demands[self.d]
            self.gap = units
            self.later[sku] -= units
        else:
            self.gap = 0

    @property
    def done(self) -> bool:
        return self.d >= len(self.demands)

    def observe(self, k: int = K_DEFAULT) -> Observation:
        _, station, sku, _ = self.demands[self.d]
        gap, later = self.gap, self.later.get(sku, 0)
        classes: dict[tuple, list[str]] = {}
        for tid in self.by_sku.get(sku, ()):
            q = self.qty[tid]
            if q > 0 and tid not in self.here:
                key = (
                    q,
                    math.floor(self.trip_s[tid][station] / TRIP_CLASS_S),
                    tid in self.used_any,
                    tid in self.transfers,
                )
                classes.setdefault(key, []).append(tid)
        total = len(classes)
        scored = []
        for members in classes.values():
            members.sort(key=lambda t: (self.trip_s[t][station], t))
            rep = members[0]
            scored.append(((self.qty[rep] < gap, self.trip_s[rep][station], rep), members))
        # half the bound for the nearest that cover the gap, the rest for the fullest: the two
        # rules an expert may follow (the static optimum, C-SGH online) both stay choosable
        near, _ = top_k(scored, (k + 1) // 2)
        taken = {id(m) for m in near}
        rest = [((-self.qty[m[0]], self.trip_s[m[0]][station], m[0]), m) for _, m in scored if id(m) not in taken]
        full, _ = top_k(rest, k - len(near))
        kept, cut = near + full, max(0, len(scored) - k)
        self._class_of = {tid: members[0] for members in kept for tid in members}
        stock = sum(self.qty[t] for t in self.by_sku.get(sku, ()) if t not in self.here)
        context = [gap, math.log1p(total), later, min(10.0, stock / max(gap + later, 1))]
        nearest = min((self.trip_s[m[0]][station] for m in kept), default=1.0)
        rows, keys = [], []
        for members in kept:
            rep = members[0]
            q, trip = self.qty[rep], self.trip_s[rep][station]
            rows.append(
                (
                    2 if rep in self.transfers else 1,
                    [
                        min(10.0, q / gap),
                        float(q >= gap),
                        trip / max(nearest, 1e-6),
                        trip - nearest,
                        math.log1p(len(members)),
                        min(10.0, later / q),
                        float(q >= gap + later),
                        float(rep in self.used_any),
                        max(-50.0, min(50.0, q - gap)),
                        *context,
                    ],
                )
            )
            keys.append(rep)
        # skipping is for a demand no stored tote can serve: transfers alone may not be worth their move
        skip_ok = all(members[0] in self.transfers for members in kept)
        return build(rows, keys, [True] * len(rows), [0.0] * 9 + context, skip_ok, cut)

    def targets(self, obs: Observation, tote_ids: list[str]) -> list[int]:
        return sorted({obs.index(self._class_of[t]) for t in tote_ids if t in self._class_of})

    def apply(self, key: str, units: int | None = None) -> None:
        if key == NO_ACTION:
            self._next_demand()
            return
        b = self.demands[self.d][0]
        give = min(self.qty[key], self.gap) if units is None else units
        self.qty[key] -= give
        self.gap -= give
        self.here.add(key)
        self.used_any.add(key)
        self.uses.append((b, key, give))
        if self.gap <= 0:
            self._next_demand()
