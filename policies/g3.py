"""G3, group-based greedy gathering (paper, Appendix A).

1. Order groups with maximal SKU overlap: a station with a free slot opens the pending
   order sharing the most SKUs with what the station already works with (first come,
   first served among equals, and to seed an empty station).
2. Batches that satisfy the most orders per tote: each uncovered SKU demand is covered by
   the fewest totes, largest qty first; a tote another station no longer needs is
   transferred instead of fetched from storage. Totes no order needs go home.
3. Robot paths execute the batches: an idle robot takes the batch (moves to one
   destination) whose first tote is nearest, up to its capacity.
Expected: few tote moves, longer makespan.
"""

from __future__ import annotations

from collections import defaultdict

from olsf.policies.tote_rules import largest_totes, return_or_transfer
from olsf.simulator.budget import Deadline
from olsf.simulator.domain import Decision, Instance
from olsf.simulator.draft import DecisionDraft
from olsf.simulator.physics import manhattan_m
from olsf.simulator.routing import plan_route
from olsf.simulator.state import ToteState, WarehouseState, fcfs_key


class G3Policy:
    name = "g3"

    def reset(self, instance: Instance, seed: int) -> None:
        self._capacity = instance.robot_model.capacity

    def replay(self, state: WarehouseState, decision: Decision) -> None:
        pass  # no memory between epochs

    def decide(self, state: WarehouseState, deadline: Deadline | None = None) -> Decision:
        draft = DecisionDraft(state)
        self._open_orders(draft)
        self._gather_totes(draft)
        for station in state.stations.values():
            for tote in draft.leaving_candidates(station):
                draft.move(tote.id, return_or_transfer(draft, tote))
        self._dispatch(draft)
        return draft.decision()

    def _open_orders(self, draft: DecisionDraft) -> None:
        pending = sorted(draft.pending_orders(), key=fcfs_key)
        for station in draft.state.stations.values():
            while pending and draft.free_slots(station) > 0:
                skus = draft.station_skus(station)
                best = max(pending, key=lambda o: len(skus.intersection(o.remaining)))
                if not skus.intersection(best.remaining):
                    best = pending[0]
                pending.remove(best)
                draft.open(best.id, station.id)

    def _gather_totes(self, draft: DecisionDraft) -> None:
        state = draft.state
        # Totes leaving each station, by SKU, in station order: moves in this loop only reserve
        # totes, so the index stays valid once reserved ones are skipped.
        spare: dict[str, list[tuple[str, ToteState]]] = defaultdict(list)
        for other in state.stations.values():
            for t in draft.leaving_candidates(other):
                if t.qty > 0:
                    spare[t.sku].append((other.id, t))
        for station in state.stations.values():
            for sku, gap in sorted(draft.uncovered(station).items()):
                if draft.buffer_room(station) <= 0:  # only moves to this station use its room
                    break
                elsewhere = [t for sid, t in spare.get(sku, ()) if sid != station.id and t.id not in draft.reserved]
                for tote in elsewhere + largest_totes(draft, sku):
                    if gap <= 0 or draft.buffer_room(station) <= 0:
                        break
                    draft.move(tote.id, station.id)
                    gap -= tote.qty

    def _dispatch(self, draft: DecisionDraft) -> None:
        state = draft.state
        batches: dict[str, list[str]] = defaultdict(list)
        for tid, move in draft.waiting_moves.items():
            batches[move.dest].append(tid)
        for rid in draft.idle_robots():
            if not batches:
                return
            pos = state.robots[rid].pos

            def first_distance(dest: str, pos=pos) -> tuple:
                origin = state.move_endpoints(draft.waiting_moves[batches[dest][0]])[0]
                return (manhattan_m(pos, state.point_of(origin)), dest)

            dest = min(batches, key=first_distance)
            taken, batches[dest] = batches[dest][: self._capacity], batches[dest][self._capacity :]
            if not batches[dest]:
                del batches[dest]
            plan_route(draft, rid, taken)
