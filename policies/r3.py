"""R3, robot-first resource routing (paper, Appendix A).

1. Robot paths from current positions and tote availability: each idle robot, nearest
   first, takes the nearest tote that covers any uncovered demand, then the nearest to
   that one, up to its capacity; totes no order needs go straight home.
2. Idle time and proximity are the resources: no batching look-ahead, no transfers.
3. Order batching fits the robots: an order opens first come first served at the free
   station closest to an idle robot.
Expected: short makespan, more tote moves.
"""

from __future__ import annotations

from dataclasses import dataclass

from olsf.policies.tote_rules import nearest_tote
from olsf.simulator.budget import Deadline
from olsf.simulator.domain import STORAGE, Decision, Instance
from olsf.simulator.draft import DecisionDraft
from olsf.simulator.physics import manhattan_m
from olsf.simulator.routing import plan_route
from olsf.simulator.state import StationState, WarehouseState, fcfs_key


@dataclass(slots=True)
class _Need:
    """A station's uncovered units of one SKU; ``gap`` shrinks as totes are sent."""

    station: StationState
    sku: str
    gap: int


class R3Policy:
    name = "r3"

    def reset(self, instance: Instance, seed: int) -> None:
        self._capacity = instance.robot_model.capacity

    def replay(self, state: WarehouseState, decision: Decision) -> None:
        pass  # no memory between epochs

    def decide(self, state: WarehouseState, deadline: Deadline | None = None) -> Decision:
        draft = DecisionDraft(state)
        self._open_orders(draft)
        for station in state.stations.values():
            for tote in draft.leaving_candidates(station):
                draft.move(tote.id, STORAGE)
        self._route_robots(draft)
        return draft.decision()

    def _open_orders(self, draft: DecisionDraft) -> None:
        state = draft.state
        robots = [state.robots[r].pos for r in draft.idle_robots()] or [r.pos for r in state.robots.values()]
        for order in sorted(draft.pending_orders(), key=fcfs_key):
            free = [s for s in state.stations.values() if draft.free_slots(s) > 0]
            if not free:
                return
            station = min(free, key=lambda s: (min(manhattan_m(s.spec.point, p) for p in robots), s.id))
            draft.open(order.id, station.id)

    def _route_robots(self, draft: DecisionDraft) -> None:
        state = draft.state
        robots = draft.idle_robots()
        if not robots:
            return
        needs = [
            _Need(station, sku, gap)
            for station in state.stations.values()
            for sku, gap in sorted(draft.uncovered(station).items())
        ]
        room = {station.id: draft.buffer_room(station) for station in state.stations.values()}
        for rid in robots:
            pos = state.robots[rid].pos
            taken: list[str] = []
            while len(taken) < self._capacity:
                best: tuple[float, str, _Need | None] | None = None
                for tid, move in draft.waiting_moves.items():
                    if tid not in taken:
                        d = manhattan_m(pos, state.point_of(state.move_endpoints(move)[0]))
                        if best is None or d < best[0]:
                            best = (d, tid, None)
                # Needs of one SKU share its nearest tote: only the first of them can be strictly nearer.
                asked: set[str] = set()
                for need in needs:
                    station, sku, gap = need.station, need.sku, need.gap
                    if gap <= 0 or room[station.id] <= 0 or sku in asked:
                        continue
                    asked.add(sku)
                    tote = nearest_tote(draft, sku, pos)
                    if tote is not None:
                        d = manhattan_m(pos, state.point_of(tote.home))
                        if best is None or d < best[0]:
                            best = (d, tote.id, need)
                if best is None:
                    break
                _, tid, served = best
                if served is not None:
                    draft.move(tid, served.station.id)
                    served.gap -= state.totes[tid].qty
                    room[served.station.id] = draft.buffer_room(served.station)
                taken.append(tid)
                pos = state.point_of(state.move_endpoints(draft.waiting_moves[tid])[0])
            if not taken:
                return
            plan_route(draft, rid, taken)
