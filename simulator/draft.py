"""A decision under construction: the order, tote and robot stages build it in sequence.

Each stage sees the state as the earlier stages left it (an order opened this epoch
already needs totes; a tote sent this epoch already covers demand and fills buffer room),
without touching the live state. Every policy builds its decision through this one
overlay, so "uncovered demand" and "free slot" mean the same thing in all of them.
"""

from __future__ import annotations

from collections import Counter, defaultdict

from olsf.simulator.domain import STORAGE, Decision, Loc, OrderOpen, RobotPlan, Stop, ToteMove
from olsf.simulator.state import StationState, ToteState, WarehouseState


class DecisionDraft:
    def __init__(self, state: WarehouseState):
        self.state = state
        self.open_orders: list[OrderOpen] = []
        self.tote_moves: list[ToteMove] = []
        self.robot_plans: list[RobotPlan] = []
        self.opened: set[str] = set()
        self.reserved: set[str] = set()  # totes moved in this draft
        self.busy: set[str] = set()  # robots planned in this draft
        self._slots_used: Counter[str] = Counter()
        self._inbound: Counter[str] = Counter()
        self._need: dict[str, Counter[str]] = defaultdict(Counter)
        self._supply: dict[str, Counter[str]] = defaultdict(Counter)
        self.waiting_moves: dict[str, ToteMove] = dict(state.unassigned)  # moves without a robot
        self._changed: set[str] = set()  # stations this draft opened an order at or moved a tote to or from

    def fork(self) -> DecisionDraft:
        """A copy to build on apart: what is built on it leaves this draft as it is (the
        state is shared, and neither changes it)."""
        twin = DecisionDraft.__new__(DecisionDraft)
        twin.state = self.state
        twin.open_orders, twin.tote_moves, twin.robot_plans = (
            list(self.open_orders),
            list(self.tote_moves),
            list(self.robot_plans),
        )
        twin.opened, twin.reserved, twin.busy = set(self.opened), set(self.reserved), set(self.busy)
        twin._slots_used, twin._inbound = Counter(self._slots_used), Counter(self._inbound)
        twin._need = defaultdict(Counter, {k: Counter(v) for k, v in self._need.items()})
        twin._supply = defaultdict(Counter, {k: Counter(v) for k, v in self._supply.items()})
        twin.waiting_moves = dict(self.waiting_moves)
        twin._changed = set(self._changed)
        return twin

    # ------------------------------------------------------------ building

    def open(self, order_id: str, station_id: str) -> None:
        self.open_orders.append(OrderOpen(order_id, station_id))
        self.opened.add(order_id)
        self._slots_used[station_id] += 1
        self._changed.add(station_id)
        for sku, qty in self.state.orders[order_id].remaining.items():
            self._need[station_id][sku] += qty

    def move(self, tote_id: str, dest: str) -> ToteMove:
        move = ToteMove(tote_id, dest)
        tote = self.state.totes[tote_id]
        self.tote_moves.append(move)
        self.reserved.add(tote_id)
        self.waiting_moves[tote_id] = move
        if tote.where == "station":
            assert tote.station is not None  # set while where == "station"
            self._supply[tote.station][tote.sku] -= tote.qty
            self._changed.add(tote.station)
        if dest != STORAGE:
            self._inbound[dest] += 1
            self._changed.add(dest)
            self._supply[dest][tote.sku] += tote.qty
        return move

    def plan(self, robot_id: str, stops: list[Stop]) -> None:
        self.robot_plans.append(RobotPlan(robot_id, tuple(stops)))
        self.busy.add(robot_id)
        for stop in stops:
            self.waiting_moves.pop(stop.tote, None)

    def decision(self) -> Decision:
        return Decision(tuple(self.open_orders), tuple(self.tote_moves), tuple(self.robot_plans))

    # ------------------------------------------------------------ queries

    def changes(self, station: StationState) -> bool:
        """Whether this draft changes what ``station`` needs or holds: else every query on it
        answers as the state's own (a policy may then reuse what it derived from the state)."""
        return station.id in self._changed

    def pending_orders(self):
        return [o for oid, o in self.state.pending.items() if oid not in self.opened]

    def free_slots(self, station: StationState) -> int:
        return station.free_slots - self._slots_used.get(station.id, 0)  # (get: a Counter's miss is slow)

    def buffer_room(self, station: StationState) -> int:
        return station.buffer_room - self._inbound.get(station.id, 0)

    def need(self, station: StationState, sku: str) -> int:
        extra = self._need.get(station.id)
        return station.need.get(sku, 0) + (extra.get(sku, 0) if extra else 0)

    def uncovered(self, station: StationState) -> dict[str, int]:
        """SKU -> units that open orders (this draft's too) need and no tote covers."""
        extra_need = self._need.get(station.id)
        extra_supply = self._supply.get(station.id)
        if extra_need:
            wanted = {}
            for sku in set(station.need) | set(extra_need):
                units = station.need.get(sku, 0) + extra_need.get(sku, 0)
                if units > 0:
                    wanted[sku] = units
        else:
            wanted = {sku: units for sku, units in station.need.items() if units > 0}
        if not wanted:
            return {}
        supply = self.state.supplies(station, wanted)
        short = {}
        for sku, units in wanted.items():
            gap = units - supply.get(sku, 0) - (extra_supply.get(sku, 0) if extra_supply else 0)
            if gap > 0:
                short[sku] = gap
        return short

    def supplied_skus(self, station: StationState) -> set[str]:
        """SKUs on totes that stay at, or are on their way to, the station (this draft's too)."""
        totes = self.state.totes
        skus = {totes[t].sku for t in station.inbound}
        skus.update(
            totes[t].sku
            for t in station.present
            if totes[t].qty > 0 and totes[t].move is None and t not in self.reserved
        )
        skus.update(totes[m.tote].sku for m in self.tote_moves if m.dest == station.id)
        return skus

    def station_skus(self, station: StationState) -> set[str]:
        """SKUs a station works with now: needed by its open orders, or on totes there or inbound."""
        state = self.state
        skus = {sku for sku, units in station.need.items() if units > 0}
        skus.update(state.totes[t].sku for t in station.present)
        skus.update(state.totes[t].sku for t in station.inbound)
        for op in self.open_orders:
            if op.station == station.id:
                skus.update(state.orders[op.order].remaining)
        return skus

    def leaving_candidates(self, station: StationState) -> list[ToteState]:
        """Idle, unreserved totes at the station that no open order (this draft's too) needs."""
        need = self._need.get(station.id)
        return [
            t
            for t in self.state.leaving_candidates(station)
            if t.id not in self.reserved and (t.qty == 0 or not need or need.get(t.sku, 0) == 0)
        ]

    def available(self, sku: str):
        """Stored totes of ``sku`` with units left that no move holds yet."""
        reserved = self.reserved  # (the state lists only totes with units left)
        return [tid for tid in self.state.available[sku] if tid not in reserved]

    def idle_robots(self) -> list[str]:
        return [rid for rid in self.state.idle_robots if rid not in self.busy]

    def endpoints(self, move: ToteMove) -> tuple[str | Loc, str | Loc]:
        return self.state.move_endpoints(move)
