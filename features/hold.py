"""Hold stage: a tote that no open order needs any more stays at its station, or goes home.

One decision per leaving tote: row 1 keeps it in the station's buffer (to serve orders
still to come without a return and a retrieval), row 2 sends it home. Keeping is masked
where the station has no free buffer place left (held totes could then block the totes its
open orders lack for good), where the tote is empty, and where every order has arrived and
no order still waiting or open elsewhere needs its SKU (it would wait for good); no action
is never valid.

There is no exact target for this choice (it trades a return now against a retrieval that
may or may not come); the shipped head imitates C-SGH's rule online (``olsf.training.
imitation.online``). Both rows carry the same features, so only their kind tells them apart.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from olsf.features.observation import Observation, build

K_DEFAULT = 2
KINDS = {1: "hold", 2: "return"}
HOLD, RETURN = "HOLD", "RETURN"
#: f0 units left, f1 pool orders needing the SKU, f2 log1p(units the waiting orders need),
#: f3 share of the orders seen that needed the SKU, f4 buffer room, f5 buffer size,
#: f6 room share, f7 all orders arrived, f8 units other stations lack of the SKU,
#: f9 log1p(orders waiting)
N_FEATURES = 10
COUPLING = ()


@dataclass
class HoldSubproblem:
    units: int
    pool_orders: int
    waiting_units: int
    seen_share: float
    buffer_room: int
    buffer: int
    all_arrived: bool
    lacking_elsewhere: int
    waiting_orders: int
    choice: str | None = None

    @property
    def done(self) -> bool:
        return self.choice is not None

    def inputs(self) -> tuple:
        """What the observation is a function of (a learned head remembers its answer on it)."""
        return (
            self.units,
            self.pool_orders,
            self.waiting_units,
            self.seen_share,
            self.buffer_room,
            self.buffer,
            self.all_arrived,
            self.lacking_elsewhere,
            self.waiting_orders,
        )

    def clone(self) -> HoldSubproblem:
        return HoldSubproblem(**{f: getattr(self, f) for f in self.__dataclass_fields__})

    def observe(self, k: int = K_DEFAULT) -> Observation:
        row = [
            self.units,
            self.pool_orders,
            math.log1p(self.waiting_units),
            self.seen_share,
            self.buffer_room,
            self.buffer,
            self.buffer_room / max(self.buffer, 1),
            float(self.all_arrived),
            self.lacking_elsewhere,
            math.log1p(self.waiting_orders),
        ]
        # a tote held with every order arrived and none needing its SKU would wait for good
        needed_later = (
            self.pool_orders > 0 or self.waiting_units > 0 or self.lacking_elsewhere > 0 or not self.all_arrived
        )
        can_hold = self.buffer_room >= 1 and self.units > 0 and needed_later
        return build([(1, row), (2, row)], [HOLD, RETURN], [can_hold, True], row, False)

    def targets(self, obs: Observation, keys: list[str]) -> list[int]:
        return sorted(obs.index(k) for k in keys)

    def apply(self, key: str) -> None:
        self.choice = key
