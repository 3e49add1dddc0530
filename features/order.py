"""Order stage: which remaining order goes to which station (rows are (order, station) pairs).

The remaining subproblem is, per station, its current bin (free slots of one wave, the
SKUs already there) and the bins after it, and the orders not yet placed (first in line
first). Orders with the same SKU set are merged into one candidate, and so are stations
in the same state (same SKUs, free slots and bins left): only the SKU sets matter to the
objective. A row is an (order class, station class) pair; the ``k`` pairs that add the
fewest new SKUs to their station survive. A station whose current bin fills moves on to
its next bin by itself.

Closing a station's current bin early (kind 2, one row per station class) is offered in
the static stage only, and masked where the remaining orders would no longer fit. Online
(``close_allowed=False``) there is one bin per station (its free slots now), no close
rows, and no action is masked: a free slot is never left idle while orders wait.
"""

from __future__ import annotations

import copy
import math

from olsf.features.observation import NO_ACTION, Observation, build, top_k

K_DEFAULT = 48
KINDS = {1: "order at station", 2: "close the station's bin"}
CLOSE = "CLOSE"
#: pair rows: f0 skus, f1 new skus at the station, f2 overlap, f3 overlap share,
#: f4 log1p(orders in class), f5 popularity, f6 line position, f7 new - fewest new (all rows),
#: f8 new - the order's fewest new over stations; station: f9 slots left, f10 bin size,
#: f11 SKUs in the bin, f12 fill share, f13 log1p(stations in class); context c0 free slots
#: now, c1 pressure (orders / capacity left), c2 log1p(orders left), c3 log1p(station classes).
#: Since olsf-features/3, scale-free columns after them (counts over the mean SKUs per order
#: ``m`` of the orders in line, so that a head trained on small baskets reads large ones on
#: the same scale): f18 skus / m, f19 new / m, f20 (new - fewest new) / m, f21 new / (SKUs in
#: the bin + skus), f22 SKUs in the bin / (m x bin size); and the profile's context, what a
#: policy can see of the orders in line and of the stock: c4 log(m), c5 the share of the
#: lines on the fifth of their SKUs asked most, c6 repeat rate (1 - distinct SKUs / lines),
#: c7 log1p(lines a tote covers: mean units per tote / mean units per line; 0 unknown).
N_FEATURES = 27
N_ORDER, N_STATION = 9, 5
#: the olsf-features/2 columns, a prefix of these: a head trained on them still reads them
V2_FEATURES = 18
N_SCALE_FREE, N_PROFILE = 5, 4
COUPLING = (1,)  # new SKUs: the tote demand this choice hands the next stage


class OrderSubproblem:
    def __init__(
        self,
        orders: list[tuple[str, frozenset[str]]],
        stations: list[tuple[str, list[int]]],
        *,
        bin_skus: dict[str, set[str]] | None = None,
        filled: dict[str, int] | None = None,
        close_allowed: bool = True,
        lines_per_tote: float = 0.0,
    ):
        """``stations``: (id, capacities of its bins, current first), in id order;
        ``bin_skus`` / ``filled``: what the current bins already hold (online: the SKUs at
        or bound for the station and its open orders' needs; the orders open there);
        ``lines_per_tote``: mean units per tote over mean units per line (0: unknown)."""
        self.orders = list(orders)  # remaining, in line order
        self.skus = dict(orders)
        self.ids = [s for s, _ in stations]
        self.capacities = {s: list(caps) for s, caps in stations}
        self.bin = dict.fromkeys(self.ids, 0)
        self.bin_skus = {s: set((bin_skus or {}).get(s, ())) for s in self.ids}
        self.filled = {s: (filled or {}).get(s, 0) for s in self.ids}
        self.close_allowed = close_allowed
        self.lines_per_tote = lines_per_tote
        self.placed: dict[str, tuple[str, int]] = {}  # order -> (station, bin index)
        self._class_of: dict[tuple, tuple] = {}

    @classmethod
    def from_input(cls, inp) -> OrderSubproblem:
        """From a static :class:`~olsf.stages.problems.OrderStageInput`: each station's waves as its bins."""
        return cls(
            list(inp.orders),
            [(s, [slots] * inp.waves) for s, slots in inp.stations],
            lines_per_tote=inp.lines_per_tote,
        )

    def clone(self) -> OrderSubproblem:
        twin = copy.copy(self)
        twin.orders, twin.placed = list(self.orders), dict(self.placed)
        twin.bin, twin.filled = dict(self.bin), dict(self.filled)
        twin.bin_skus = {s: set(v) for s, v in self.bin_skus.items()}
        return twin

    # ------------------------------------------------------------ queries

    @property
    def done(self) -> bool:
        return not self.orders

    def slots_at(self, station: str) -> int:
        caps = self.capacities[station]
        b = self.bin[station]
        return caps[b] - self.filled[station] if b < len(caps) else 0

    @property
    def slots_left(self) -> int:
        """Free slots in the stations' current bins."""
        return sum(self.slots_at(s) for s in self.ids)

    def capacity_left(self) -> int:
        return sum(self.slots_at(s) + sum(self.capacities[s][self.bin[s] + 1 :]) for s in self.ids)

    def has_later_bin(self, station: str) -> bool:
        return self.bin[station] + 1 < len(self.capacities[station])

    def station_classes(self) -> list[list[str]]:
        """Stations with free slots, those in the same state merged (first by id first)."""
        classes: dict[tuple, list[str]] = {}
        for s in self.ids:
            if self.slots_at(s) > 0:
                caps = self.capacities[s]
                key = (frozenset(self.bin_skus[s]), self.slots_at(s), self.filled[s], tuple(caps[self.bin[s] :]))
                classes.setdefault(key, []).append(s)
        return list(classes.values())

    def observe(self, k: int = K_DEFAULT) -> Observation:
        order_classes: dict[frozenset[str], list[str]] = {}
        sku_orders: dict[str, int] = {}
        for oid, skus in self.orders:
            order_classes.setdefault(skus, []).append(oid)
            for s in skus:
                sku_orders[s] = sku_orders.get(s, 0) + 1
        position = {oid: i for i, (oid, _) in enumerate(self.orders)}
        n = len(self.orders)
        stations = self.station_classes()
        capacity_left = self.capacity_left()
        lines = sum(sku_orders.values())
        m = lines / max(n, 1) or 1.0
        top = sorted(sku_orders.values(), reverse=True)[: max(1, math.ceil(len(sku_orders) / 5))]
        context = [self.slots_left, min(1.0, n / max(capacity_left, 1)), math.log1p(n), math.log1p(len(stations))]
        profile = [
            math.log(m),
            sum(top) / max(lines, 1),
            1 - len(sku_orders) / max(lines, 1),
            math.log1p(self.lines_per_tote),
        ]
        station_rows = {}
        for members in stations:
            s = members[0]
            cap = self.capacities[s][min(self.bin[s], len(self.capacities[s]) - 1)]
            station_rows[s] = [
                self.slots_at(s),
                cap,
                len(self.bin_skus[s]),
                self.filled[s] / max(cap, 1),
                math.log1p(len(members)),
            ]
        rank = {s: i for i, s in enumerate(self.ids)}
        scored = []
        for skus, members in order_classes.items():
            news = {st[0]: len(skus - self.bin_skus[st[0]]) for st in stations}
            best_new = min(news.values(), default=0)
            for st in stations:
                new = news[st[0]]
                score = (new, -(len(skus) - new), position[members[0]], rank[st[0]])
                scored.append((score, (skus, members, st, new, best_new)))
        kept, cut = top_k(scored, k)
        fewest = min((item[3] for item in kept), default=0)
        self._class_of = {}
        rows, keys, valid = [], [], []
        for skus, members, st, new, best_new in kept:
            overlap = len(skus) - new
            popularity = sum((sku_orders[s] - 1) for s in skus) / (len(skus) * max(n - 1, 1)) if skus else 0.0
            order_part = [
                len(skus),
                new,
                overlap,
                overlap / max(len(skus), 1),
                math.log1p(len(members)),
                popularity,
                position[members[0]] / max(n, 1),
                new - fewest,
                new - best_new,
            ]
            in_bin = len(self.bin_skus[st[0]])
            scale_free = [
                len(skus) / m,
                new / m,
                (new - fewest) / m,
                new / max(in_bin + len(skus), 1),
                in_bin / (m * station_rows[st[0]][1] or 1.0),
            ]
            key = (members[0], st[0])
            rows.append((1, order_part + station_rows[st[0]] + context + scale_free + profile))
            keys.append(key)
            valid.append(True)
            for oid in members:
                for s in st:
                    self._class_of[(oid, s)] = key
        if self.close_allowed:
            for st in stations:
                s = st[0]
                if self.filled[s] == 0 or not self.has_later_bin(s):
                    continue
                key = (CLOSE, s)
                in_bin = len(self.bin_skus[s])
                scale_free = [0.0] * (N_SCALE_FREE - 1) + [in_bin / (m * station_rows[s][1] or 1.0)]
                rows.append((2, [0.0] * N_ORDER + station_rows[s] + context + scale_free + profile))
                keys.append(key)
                valid.append(n <= capacity_left - self.slots_at(s))
                for other in st:
                    self._class_of[(CLOSE, other)] = key
        no_action = [0.0] * (N_ORDER + N_STATION) + context + [0.0] * N_SCALE_FREE + profile
        return build(rows, keys, valid, no_action, False, cut)

    def targets(self, obs: Observation, keys: list[tuple]) -> list[int]:
        """Rows holding any of the expert's equally good actions ((order, station) or (CLOSE, station))."""
        return sorted({obs.index(self._class_of[key]) for key in keys if key in self._class_of})

    # ------------------------------------------------------------ transition

    def apply(self, key: tuple[str, str] | str) -> None:
        if key == NO_ACTION:
            return
        assert not isinstance(key, str), key  # an (order or CLOSE, station) pair
        what, station = key
        if what == CLOSE:
            self._next_bin(station)
            return
        self.orders = [(o, s) for o, s in self.orders if o != what]
        self.placed[what] = (station, self.bin[station])
        self.bin_skus[station] |= self.skus[what]
        self.filled[station] += 1
        if self.slots_at(station) <= 0 and self.has_later_bin(station):
            self._next_bin(station)

    def _next_bin(self, station: str) -> None:
        self.bin[station] += 1
        self.bin_skus[station] = set()
        self.filled[station] = 0

    def assignment(self) -> dict:
        """order -> (station, wave): the static stage's bins."""
        return {oid: (station, b) for oid, (station, b) in self.placed.items()}


def expert_in_pairs(sub: OrderSubproblem, steps: list) -> list[tuple[tuple, list[tuple]]]:
    """An expert's bins (``steps``: order ids in bin order, ``"CLOSE"`` between bins) as
    (action, equally good actions) on this action space, replayed on a copy of ``sub``.

    Bins of one size are interchangeable (the objective has no travel), so a station's
    fresh bin may take any expert bin not yet begun that fits; a begun bin takes its
    missing orders, and closes once it has them all.
    """
    groups: list[list[str]] = [[]]
    for action, _ in steps:
        if action == CLOSE:
            groups.append([])
        else:
            groups[-1].append(action)
    groups = [g for g in groups if g]
    sub = sub.clone()
    mapped: dict[tuple[str, int], int] = {}  # (station, bin) -> expert bin
    begun: set[int] = set()
    plan = []
    while not sub.done:
        best = []
        for s in sub.ids:
            room = sub.slots_at(s)
            if room <= 0:
                continue
            g = mapped.get((s, sub.bin[s]))
            if g is None:
                if sub.filled[s] == 0:
                    best += [(o, s) for i, grp in enumerate(groups) if i not in begun and len(grp) <= room for o in grp]
                continue
            missing = [o for o in groups[g] if o not in sub.placed]
            if missing:
                best += [(o, s) for o in missing]
            elif sub.has_later_bin(s):
                best.append((CLOSE, s))
        if not best:
            raise ValueError("the expert's bins do not fit this subproblem's stations")
        action = best[0]
        what, s = action
        if what != CLOSE and (s, sub.bin[s]) not in mapped:
            g = next(i for i, grp in enumerate(groups) if what in grp)
            mapped[(s, sub.bin[s])] = g
            begun.add(g)
        plan.append((action, best))
        sub.apply(action)
    return plan
