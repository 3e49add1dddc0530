"""Order stage: fill the current bin (a station's free slots, one wave) with orders.

The remaining subproblem is the current bin's SKU set and free slots, the orders not yet
placed (first in line first) and the capacity of the bins after this one. Orders with the
same SKU set are merged into one candidate (only the SKU set matters to the objective);
the ``k`` candidates that add the fewest new SKUs to the bin survive. No action closes the
bin; it is masked where the remaining orders would no longer fit in the later bins, and
online (``close_allowed=False``), where a free slot is never left idle while orders wait.
"""

from __future__ import annotations

import copy
import math

from olsf.features.observation import NO_ACTION, Observation, build, top_k

K_DEFAULT = 32
KINDS = {1: "order"}
#: f0 skus, f1 new skus, f2 overlap, f3 overlap share, f4 log1p(count), f5 popularity,
#: f6 line position, f7 new - fewest new; context c0 slots left, c1 bin size, c2 bin skus,
#: c3 pressure (orders / capacity left), c4 fill share, c5 log1p(orders left)
N_FEATURES = 14
COUPLING = (1,)  # new SKUs: the tote demand this choice hands the next stage


class OrderSubproblem:
    def __init__(
        self,
        orders: list[tuple[str, frozenset[str]]],
        capacities: list[int],
        *,
        bin_skus: set[str] | None = None,
        filled: int = 0,
        close_allowed: bool = True,
    ):
        self.orders = list(orders)  # remaining, in line order
        self.skus = dict(orders)
        self.capacities = capacities  # of the current bin, then the bins after it
        self.bin = 0
        self.bin_skus = set(bin_skus or ())
        self.filled = filled  # orders in the current bin (online: already open there)
        self.close_allowed = close_allowed
        self.groups: list[list[str]] = [[]]
        self._class_of: dict[str, str] = {}

    @classmethod
    def from_input(cls, inp) -> OrderSubproblem:
        """From a static :class:`~olsf.stages.problems.OrderStageInput`: bins in canonical order."""
        slots = dict(inp.stations)
        return cls(list(inp.orders), [slots[s] for s, _ in inp.bins])

    def clone(self) -> OrderSubproblem:
        twin = copy.copy(self)
        twin.orders, twin.bin_skus, twin.groups = list(self.orders), set(self.bin_skus), [list(g) for g in self.groups]
        return twin

    # ------------------------------------------------------------ queries

    @property
    def done(self) -> bool:
        return not self.orders

    @property
    def slots_left(self) -> int:
        return self.capacities[self.bin] - self.filled if self.bin < len(self.capacities) else 0

    def later_capacity(self) -> int:
        return sum(self.capacities[self.bin + 1 :])

    def observe(self, k: int = K_DEFAULT) -> Observation:
        classes: dict[frozenset[str], list[str]] = {}
        for oid, skus in self.orders:
            classes.setdefault(skus, []).append(oid)
        sku_orders: dict[str, int] = {}
        for _, skus in self.orders:
            for s in skus:
                sku_orders[s] = sku_orders.get(s, 0) + 1
        position = {oid: i for i, (oid, _) in enumerate(self.orders)}
        n = len(self.orders)
        scored = []
        for skus, members in classes.items():
            new = len(skus - self.bin_skus)
            scored.append(((new, -(len(skus) - new), position[members[0]]), (skus, members)))
        kept, cut = top_k(scored, k)
        self._class_of = {oid: members[0] for _, members in kept for oid in members}
        cap = self.capacities[min(self.bin, len(self.capacities) - 1)]
        left = self.slots_left
        capacity_left = left + self.later_capacity()
        context = [
            left,
            cap,
            len(self.bin_skus),
            min(1.0, n / max(capacity_left, 1)),
            self.filled / max(cap, 1),
            math.log1p(n),
        ]
        fewest = min((len(skus - self.bin_skus) for skus, _ in kept), default=0)
        rows, keys = [], []
        for skus, members in kept:
            new = len(skus - self.bin_skus)
            overlap = len(skus) - new
            popularity = sum((sku_orders[s] - 1) for s in skus) / (len(skus) * max(n - 1, 1)) if skus else 0.0
            rows.append(
                (
                    1,
                    [
                        len(skus),
                        new,
                        overlap,
                        overlap / max(len(skus), 1),
                        math.log1p(len(members)),
                        popularity,
                        position[members[0]] / max(n, 1),
                        new - fewest,
                        *context,
                    ],
                )
            )
            keys.append(members[0])
        valid = [left > 0] * len(rows)
        close_ok = self.close_allowed and self.bin + 1 < len(self.capacities) and n <= self.later_capacity()
        return build(rows, keys, valid, [0.0] * 8 + context, close_ok or left <= 0, cut)

    def targets(self, obs: Observation, action_ids: list[str]) -> list[int]:
        """Rows holding any of the expert's equally good actions (an order id or CLOSE)."""
        rows = set()
        for a in action_ids:
            if a in ("CLOSE", NO_ACTION):
                rows.add(0)
            elif a in self._class_of:
                rows.add(obs.index(self._class_of[a]))
        return sorted(rows)

    # ------------------------------------------------------------ transition

    def apply(self, key: str) -> None:
        if key in (NO_ACTION, "CLOSE"):
            self.bin += 1
            self.bin_skus = set()
            self.filled = 0
            self.groups.append([])
            return
        self.orders = [(o, s) for o, s in self.orders if o != key]
        self.bin_skus |= self.skus[key]
        self.filled += 1
        self.groups[-1].append(key)

    def assignment(self, bins: list) -> dict:
        """order -> bin, the k-th group of orders in ``bins[k]``."""
        return {oid: tuple(bins[b]) for b, group in enumerate(self.groups) for oid in group}
