"""C-SGH, the collaborative SKU-group heuristic (paper, Appendix A), our strong baseline.

At every epoch, in a rolling horizon:

1. **Active order window.** The ``window`` pending orders first in line (priority, then
   arrival) form the active pool. A free slot at station ``s`` opens the pool order with
   the highest affinity: 2 per SKU already on a tote at or bound for ``s``, 1 per SKU the
   open orders at ``s`` need (a tote will come anyway), plus age and priority terms so
   that no order starves.
2. **SKU-overlap batching utility.** Each uncovered SKU demand at a station is a candidate
   task with ``f_batch`` = open orders there needing the SKU + ``pool_weight`` x pool
   orders needing it. A spare tote at another station that covers the demand is taken
   first (a transfer saves a return and a retrieval; it earns ``transfer_bonus``), else a
   stored tote: the fullest (``prefer_large``) or the nearest that covers the demand.
   Totes no open order needs become return tasks, unless the station has room and a pool
   order, or the SKU's popularity so far (``hold_share`` of the orders seen needed it),
   makes it likely to be needed there again soon: then the tote stays to batch.
3. **Robot-tote assignment** as maximum-weight bipartite matching, solved by the
   Hungarian method (``scipy.optimize.linear_sum_assignment``), with
   ``w[r, t] = alpha * f_batch(t) - beta * f_travel(r, t)``, ``f_travel`` the robot's
   minutes to the tote and on to its destination, handling included.
4. A multi-tote robot then fills its remaining capacity with the unmatched tasks whose
   value exceeds the detour they cost (same weights), e.g. returns at the station where
   it delivers.

The defaults were chosen by grid search on training seeds 1000-1001 (``bench/tune_csgh.py``;
docs/baselines.md has the grid); benchmarks report seeds below 1000.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from olsf.simulator.domain import STORAGE, Decision, Instance, Point
from olsf.simulator.draft import DecisionDraft
from olsf.simulator.physics import manhattan_m
from olsf.simulator.routing import place_time_s, plan_route
from olsf.simulator.state import StationState, ToteState, WarehouseState, fcfs_key


@dataclass(frozen=True, slots=True)
class CSGHParams:
    alpha: float = 1.0  # weight of the batching utility
    beta: float = 8.0  # weight of robot minutes (only beta / alpha matters to the matching)
    window: float = 1000  # pending orders in the active pool
    pool_weight: float = 0.5  # a pool order's share in f_batch next to an open order's
    transfer_bonus: float = 1.0  # utility of saving a return and a retrieval
    return_utility: float = 0.5  # base utility of taking an unneeded tote home
    age_scale_s: float = 600.0  # waiting this long is worth one SKU of affinity
    priority_weight: float = 0.5  # affinity of one priority level
    prefer_large: float = 1.0  # 1: fetch the fullest stored tote, 0: the nearest that covers the gap
    hold_reserve: float = 2  # buffer room a station keeps free while it holds totes
    hold_share: float = 0.05  # hold an unneeded tote if this share of orders seen so far needs its SKU


@dataclass(slots=True)
class ScoredMove:
    tote: ToteState
    dest: str  # station id or STORAGE
    value: float  # alpha-free utility (f_batch, bonuses)
    origin: Point
    dest_point: Point
    work_s: float  # origin handling + travel to destination + destination handling
    existing: bool = False  # a move decided earlier that waits for a robot


class CSGHPolicy:
    name = "csgh"

    def __init__(self, params: CSGHParams | None = None):
        self.params = params or CSGHParams()

    def reset(self, instance: Instance, seed: int) -> None:
        self._capacity = instance.robot_model.capacity
        self._v = instance.robot_model.v_floor_mps
        self._seen: set[str] = set()
        self._sku_orders: dict[str, int] = {}  # SKU -> arrived orders that needed it

    def _observe(self, state: WarehouseState) -> None:
        for oid in state.pending:
            if oid not in self._seen:
                self._seen.add(oid)
                for sku in state.orders[oid].order.lines:
                    self._sku_orders[sku.sku] = self._sku_orders.get(sku.sku, 0) + 1

    def decide(self, state: WarehouseState, deadline: float | None = None) -> Decision:
        self._observe(state)
        draft = DecisionDraft(state)
        pool = sorted(draft.pending_orders(), key=fcfs_key)[: int(self.params.window)]
        pool = self._open_orders(draft, pool)
        pool_demand: dict[str, int] = {}
        for order in pool:
            for sku in order.remaining:
                pool_demand[sku] = pool_demand.get(sku, 0) + 1
        robots = draft.idle_robots()
        if robots:
            tasks = self._tasks(draft, pool_demand)
            if tasks:
                self._assign(draft, robots, tasks)
        return draft.decision()

    # ---------------------------------------------------------- order stage

    def _open_orders(self, draft: DecisionDraft, pool: list) -> list:
        p = self.params
        state = draft.state
        free = [s for s in state.stations.values() if draft.free_slots(s) > 0]
        if not free or not pool:
            return pool
        supplied = {s.id: draft.supplied_skus(s) for s in free}
        needed = {s.id: {k for k, v in s.need.items() if v > 0} for s in free}
        while free and pool:
            best = None
            for order in pool:
                base = p.priority_weight * order.order.priority + (state.now - order.order.arrival_s) / p.age_scale_s
                for s in free:
                    score = base
                    for sku in order.remaining:
                        if sku in supplied[s.id]:
                            score += 2.0
                        elif sku in needed[s.id]:
                            score += 1.0
                    if best is None or score > best[0]:
                        best = (score, order, s)
            _, order, station = best
            draft.open(order.id, station.id)
            pool.remove(order)
            needed[station.id].update(order.remaining)
            if draft.free_slots(station) == 0:
                free.remove(station)
        return pool

    # ----------------------------------------------------------- tote stage

    def _tasks(self, draft: DecisionDraft, pool_demand: dict[str, int]) -> list[ScoredMove]:
        p = self.params
        state = draft.state
        spare: dict[str, list[ToteState]] = {}
        for station in state.stations.values():
            for tote in draft.leaving_candidates(station):
                spare.setdefault(tote.sku, []).append(tote)
        used: set[str] = set()
        tasks: list[ScoredMove] = []
        for station in state.stations.values():
            room = draft.buffer_room(station)
            if room <= 0:
                continue
            open_counts = self._open_counts(draft, station)
            needs = sorted(draft.uncovered(station).items(), key=lambda kv: (-open_counts.get(kv[0], 0), kv[0]))
            for sku, gap in needs[:room]:
                f_batch = open_counts.get(sku, 0) + p.pool_weight * pool_demand.get(sku, 0)
                tote = self._pick_tote(draft, station, sku, gap, spare.get(sku, ()), used)
                if tote is None:
                    continue
                used.add(tote.id)
                bonus = p.transfer_bonus if tote.where == "station" else 0.0
                tasks.append(self._task(state, tote, station.id, f_batch + bonus))
        for station in state.stations.values():
            hold = station.buffer_room >= self.params.hold_reserve
            for tote in draft.leaving_candidates(station):
                if tote.id in used:
                    continue
                if (
                    hold
                    and tote.qty > 0
                    and (pool_demand.get(tote.sku, 0) > 0 or (not state.all_arrived and self._popular(tote.sku)))
                ):
                    continue
                pressure = 1.0 - max(draft.buffer_room(station), 0) / station.spec.buffer
                tasks.append(self._task(state, tote, STORAGE, p.return_utility + pressure))
        for tid, move in draft.waiting_moves.items():  # moves decided earlier without a robot
            tasks.append(self._task(state, state.totes[tid], move.dest, 1.0, existing=True))
        return tasks

    def _popular(self, sku: str) -> bool:
        return self._sku_orders.get(sku, 0) >= self.params.hold_share * max(len(self._seen), 1)

    @staticmethod
    def _open_counts(draft: DecisionDraft, station: StationState) -> dict[str, int]:
        counts: dict[str, int] = {}
        orders = draft.state.orders
        ids = list(station.open_orders) + [op.order for op in draft.open_orders if op.station == station.id]
        for oid in ids:
            for sku, units in orders[oid].remaining.items():
                if units > 0:
                    counts[sku] = counts.get(sku, 0) + 1
        return counts

    def _pick_tote(self, draft, station: StationState, sku: str, gap: int, spare, used) -> ToteState | None:
        """A spare tote elsewhere if one covers the gap, else the nearest stored tote that does,
        else the largest."""
        state = draft.state
        for tote in spare:
            if tote.id not in used and tote.station != station.id and tote.qty >= gap:
                return tote
        best, best_key = None, None
        for tid in draft.available(sku):
            if tid in used:
                continue
            tote = state.totes[tid]
            covers = tote.qty >= gap
            if self.params.prefer_large:
                key = (-tote.qty, manhattan_m(station.spec.point, state.point_of(tote.home)), tid)
            else:
                key = (
                    not covers,
                    manhattan_m(station.spec.point, state.point_of(tote.home)) if covers else -tote.qty,
                    tid,
                )
            if best_key is None or key < best_key:
                best, best_key = tote, key
        return best

    def _task(
        self, state: WarehouseState, tote: ToteState, dest: str, value: float, existing: bool = False
    ) -> ScoredMove:
        origin_place = state.place_of(tote)
        dest_place = tote.home if dest == STORAGE else dest
        origin, dest_point = state.point_of(origin_place), state.point_of(dest_place)
        work = (
            place_time_s(state, origin_place)
            + manhattan_m(origin, dest_point) / self._v
            + place_time_s(state, dest_place)
        )
        return ScoredMove(tote, dest, value, origin, dest_point, work, existing)

    # ---------------------------------------------------------- robot stage

    def _assign(self, draft: DecisionDraft, robots: list[str], tasks: list[ScoredMove]) -> None:
        p = self.params
        state = draft.state
        pos = np.array([state.robots[r].pos for r in robots])
        origins = np.array([t.origin for t in tasks])
        to_origin_s = np.abs(pos[:, None, :] - origins[None, :, :]).sum(axis=2) / self._v
        work_s = np.array([t.work_s for t in tasks])
        value = np.array([t.value for t in tasks])
        weights = p.alpha * value[None, :] - p.beta * (to_origin_s + work_s[None, :]) / 60.0
        rows, cols = linear_sum_assignment(weights, maximize=True)
        matched = set(cols.tolist())
        rest = [k for k in range(len(tasks)) if k not in matched]
        for r, k in zip(rows.tolist(), cols.tolist()):
            chosen = [tasks[k]]
            if self._capacity > 1:
                chosen += self._fill(tasks, rest, chosen[0])
            for task in chosen:
                if not task.existing:
                    draft.move(task.tote.id, task.dest)
            plan_route(draft, robots[r], [t.tote.id for t in chosen])

    def _fill(self, tasks: list[ScoredMove], rest: list[int], lead: ScoredMove) -> list[ScoredMove]:
        """Unmatched tasks worth their detour from the lead task's trip, up to capacity."""
        p = self.params
        points = [lead.origin, lead.dest_point]
        extra: list[ScoredMove] = []
        while rest and len(extra) + 1 < self._capacity:
            best = None
            for k in rest:
                task = tasks[k]
                detour_m = min(manhattan_m(task.origin, q) for q in points) + min(
                    manhattan_m(task.dest_point, q) for q in points
                )
                gain = (
                    p.alpha * task.value
                    - p.beta
                    * (detour_m / self._v + task.work_s - manhattan_m(task.origin, task.dest_point) / self._v)
                    / 60.0
                )
                if gain > 0 and (best is None or gain > best[0]):
                    best = (gain, k)
            if best is None:
                break
            rest.remove(best[1])
            task = tasks[best[1]]
            extra.append(task)
            points += [task.origin, task.dest_point]
        return extra
