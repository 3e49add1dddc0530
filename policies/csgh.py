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

C-SGH is the epoch pipeline (:mod:`olsf.policies.pipeline`) with the four C-SGH choosers
below (:func:`olsf.policies.compose.csgh` composes them); the task list and its values are
the pipeline's. Its parameters and their named
settings are in :mod:`olsf.policies.csgh_params` (docs/baselines.md says how they were
tuned); benchmarks report seeds the tuning never saw.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import linear_sum_assignment

from olsf.policies.csgh_params import CSGHParams, Preset, for_system
from olsf.policies.kept_views import StaleView, checking
from olsf.policies.pipeline import Demand, Epoch, ScoredMove, covering_transfer
from olsf.simulator.domain import Instance, Point
from olsf.simulator.physics import manhattan_m
from olsf.simulator.routing import plan_route
from olsf.simulator.state import StationState, ToteState, WarehouseState

#: a stage C-SGH's chooser decided, as the decision service reports it (``policy`` per stage)
RULE_LABEL = "csgh-rule"


class _Params:
    """A chooser on C-SGH's parameters: one setting, or one per system (chosen at ``reset``)."""

    def __init__(self, preset: Preset):
        self.preset = preset
        self._params = preset if isinstance(preset, CSGHParams) else None

    @property
    def params(self) -> CSGHParams:
        """The setting in use: the one given, or the instance's system's (chosen at ``reset``)."""
        if self._params is None:
            raise RuntimeError(f"{type(self).__name__}: reset() chooses the per-system parameters before a decision")
        return self._params

    def reset(self, instance: Instance, seed: int) -> None:
        self._params = for_system(self.preset, instance.system)


class CSGHOrder(_Params):
    """A free slot opens the pool order with the highest affinity to its station.

    Slot by slot, the (order, station) pair of highest score opens (the first in pool
    order, then station order, on a tie). The scores live in a matrix: opening an order
    changes only its row (gone) and its station's column (what the station needs), so one
    slot costs one column, not the whole pool times every station (the first decision of
    an L-15 shift fills 64 slots)."""

    def open_orders(self, epoch: Epoch) -> None:
        p = self.params
        draft, state, pool = epoch.draft, epoch.state, epoch.pool
        if not state.slots_free:  # no slot anywhere (most epochs of a busy shift; none is ever overfilled)
            return
        free = [s for s in state.stations.values() if draft.free_slots(s) > 0]
        if not free or not pool:
            return
        supplied = {s.id: draft.supplied_skus(s) for s in free}
        needed = {s.id: {k for k, v in s.need.items() if v > 0} for s in free}
        base = [p.priority_weight * o.order.priority + (state.now - o.order.arrival_s) / p.age_scale_s for o in pool]

        def score(i: int, station: StationState) -> float:
            value = base[i]  # summed in the same order as ever: the same float, the same ties
            for sku in pool[i].remaining:
                if sku in supplied[station.id]:
                    value += 2.0
                elif sku in needed[station.id]:
                    value += 1.0
            return value

        scores = np.array([[score(i, s) for s in free] for i in range(len(pool))], dtype=np.float64)
        while free and pool:
            i, j = divmod(int(np.argmax(scores)), len(free))  # the first maximum, row-major
            order, station = pool[i], free[j]
            draft.open(order.id, station.id)
            del pool[i], base[i]
            scores = np.delete(scores, i, axis=0)
            needed[station.id].update(order.remaining)
            if draft.free_slots(station) == 0:
                del free[j]
                scores = np.delete(scores, j, axis=1)
            else:
                scores[:, j] = [score(k, station) for k in range(len(pool))]


class CSGHTote(_Params):
    """A covering transfer first, else the fullest stored tote (or the nearest that covers the gap).

    The stored tote chosen for a station and gap depends only on the SKU's stored totes, so
    it is remembered until they change (``state.stock_version``): a shift asks the same
    question at every epoch until a tote of the SKU leaves or comes home. Its answer is a
    function of the demand alone (``answers_from_demand``), so the pipeline asks it once per
    demand and keeps the answer while the demand stays."""

    answers_from_demand = True

    def __init__(self, preset: Preset):
        super().__init__(preset)
        self.check = checking()  # choose afresh too, and compare
        self._state: WarehouseState | None = None
        self._chosen: dict[str, tuple[int, dict[tuple[str, int], ToteState | None]]] = {}

    def reset(self, instance: Instance, seed: int) -> None:
        super().reset(instance, seed)
        self._state, self._chosen = None, {}

    def pick(self, epoch: Epoch, demand: Demand) -> ToteState | None:
        transfer = covering_transfer(demand)
        if transfer is not None:
            return transfer
        if not demand.stored:
            return None
        state, sku = epoch.state, demand.sku
        if len(demand.stored) != len(state.available[sku]):  # some taken this epoch: not the usual question
            return self._stored(state, demand)
        if state is not self._state:
            self._state, self._chosen = state, {}
        version = state.stock_version[sku]
        known = self._chosen.get(sku)
        if known is None or known[0] != version:
            known = self._chosen[sku] = (version, {})
        chosen = known[1]
        key = (demand.station.id, 0 if self.params.prefer_large else demand.gap)
        tote = chosen.get(key)
        if tote is None:
            tote = chosen[key] = self._stored(state, demand)
        elif self.check and tote is not self._stored(state, demand):
            raise StaleView(f"{sku} for {key}: remembered {tote.id}, chosen afresh otherwise")
        return tote

    def _stored(self, state, demand: Demand) -> ToteState:
        station, gap = demand.station, demand.gap
        # the same order as the key (-qty, distance, id) or (not covers, distance | -qty, id),
        # with distances only for the totes that can still win (a shift-scale stage: many totes a SKU)
        if self.params.prefer_large:
            top, near = -1, []
            for tid in demand.stored:  # the fullest, in one pass
                tote = state.totes[tid]
                if tote.qty > top:
                    top, near = tote.qty, [tote]
                elif tote.qty == top:
                    near.append(tote)
        else:
            totes = [state.totes[tid] for tid in demand.stored]
            near = [t for t in totes if t.qty >= gap]
            if not near:
                return min(totes, key=lambda t: (-t.qty, t.id))
        point = station.spec.point
        return min(near, key=lambda t: (manhattan_m(point, state.point_of(t.home)), t.id))


class CSGHHold(_Params):
    """Keep an unneeded tote at its station while there is room and a pool order needs its
    SKU, or (more orders to come) its SKU is popular among the orders seen so far. A station
    holds only while at least one buffer place stays free, so it can always receive what its
    open orders lack (with none free, held totes could block it for good)."""

    def hold(self, epoch: Epoch, station: StationState, tote: ToteState) -> bool:
        p = self.params
        if station.buffer_room < max(p.hold_reserve, 1) or tote.qty <= 0:
            return False
        if epoch.pool_demand.get(tote.sku, 0) > 0:
            return True
        return not epoch.state.all_arrived and epoch.popularity.share_at_least(tote.sku, p.hold_share)


class CSGHRobot(_Params):
    """Maximum-weight robot-task matching (Hungarian), then capacity filled with detours worth taking."""

    def assign(self, epoch: Epoch, robots: list[str], tasks: list[ScoredMove]) -> None:
        p = self.params
        draft, state = epoch.draft, epoch.state
        v = state.instance.robot_model.v_floor_mps
        capacity = state.instance.robot_model.capacity
        if len(robots) == 1:  # most epochs of a shift: one robot came free
            rows, cols = [0], [first_best(state.robots[robots[0]].pos, tasks, p.alpha, p.beta, v)]
        else:
            pos = np.array([state.robots[r].pos for r in robots])
            origins = np.array([t.origin for t in tasks])
            to_origin_s = np.abs(pos[:, None, :] - origins[None, :, :]).sum(axis=2) / v
            work_s = np.array([t.work_s for t in tasks])
            value = np.array([t.value for t in tasks])
            weights = p.alpha * value[None, :] - p.beta * (to_origin_s + work_s[None, :]) / 60.0
            matching = linear_sum_assignment(weights, maximize=True)
            rows, cols = matching[0].tolist(), matching[1].tolist()
        hopeful = self._hopeful(tasks, set(cols), v) if capacity > 1 else []
        for r, k in zip(rows, cols):
            chosen = [tasks[k]]
            if hopeful:
                chosen += self._fill(tasks, hopeful, chosen[0], capacity, v)
            for task in chosen:
                if not task.existing:
                    draft.move(task.tote.id, task.dest)
            plan_route(draft, robots[r], [t.tote.id for t in chosen])

    def _hopeful(self, tasks: list[ScoredMove], matched: set[int], v: float) -> list[int]:
        """The unmatched tasks that could gain on some trip: a task's gain with no detour at
        all bounds every gain it can have (the detour only adds, and each rounding keeps the
        order), so one whose bound is not positive never joins."""
        p = self.params
        if p.beta < 0:  # the bound holds for a non-negative weight of robot minutes only
            return [k for k in range(len(tasks)) if k not in matched]
        alpha, beta = p.alpha, p.beta
        hopeful = []
        for k, task in enumerate(tasks):
            (ox, oy), (dx, dy) = task.origin, task.dest_point
            own_m = abs(ox - dx) + abs(oy - dy)
            if alpha * task.value - beta * (task.work_s - own_m / v) / 60.0 > 0 and k not in matched:
                hopeful.append(k)
        return hopeful

    def _fill(self, tasks: list[ScoredMove], hopeful: list[int], lead: ScoredMove, capacity: int, v: float):
        """Unmatched tasks worth their detour from the lead task's trip, up to capacity: the
        task of highest positive gain (the first on a tie) joins, until none gains.

        One pass over the hopeful unmatched tasks (``_hopeful``: the others never gain) per
        task added: it brings each one's distances to the trip up to date with the added
        task's ends (a minimum is the same in any order) and finds the next best, with
        ``physics.manhattan_m``'s sum written out: the same floats, so the same tasks, as a
        pass that measured every unmatched task to every trip point."""
        p = self.params
        alpha, beta = p.alpha, p.beta
        near: dict[int, list[float]] = {}  # task -> [origin to trip, destination to trip, own length]
        (ax, ay), (bx, by) = lead.origin, lead.dest_point
        best, best_gain = -1, 0.0
        for k in hopeful:
            task = tasks[k]
            (ox, oy), (dx, dy) = task.origin, task.dest_point
            ends = near[k] = [
                min(abs(ox - ax) + abs(oy - ay), abs(ox - bx) + abs(oy - by)),
                min(abs(dx - ax) + abs(dy - ay), abs(dx - bx) + abs(dy - by)),
                abs(ox - dx) + abs(oy - dy),
            ]
            gain = alpha * task.value - beta * ((ends[0] + ends[1]) / v + task.work_s - ends[2] / v) / 60.0
            if gain > 0 and (best < 0 or gain > best_gain):
                best, best_gain = k, gain
        extra: list[ScoredMove] = []
        while best >= 0:
            hopeful.remove(best)
            added = tasks[best]
            extra.append(added)
            if len(extra) + 1 >= capacity:
                break
            (ax, ay), (bx, by) = added.origin, added.dest_point
            best, best_gain = -1, 0.0
            for k in hopeful:
                task, ends = tasks[k], near[k]
                (ox, oy), (dx, dy) = task.origin, task.dest_point
                ends[0] = min(ends[0], abs(ox - ax) + abs(oy - ay), abs(ox - bx) + abs(oy - by))
                ends[1] = min(ends[1], abs(dx - ax) + abs(dy - ay), abs(dx - bx) + abs(dy - by))
                gain = alpha * task.value - beta * ((ends[0] + ends[1]) / v + task.work_s - ends[2] / v) / 60.0
                if gain > 0 and (best < 0 or gain > best_gain):
                    best, best_gain = k, gain
        return extra


def first_best(pos: Point, tasks: list[ScoredMove], alpha: float, beta: float, v: float) -> int:
    """The task a matching of one robot at ``pos`` gets: the first of highest weight, as
    ``linear_sum_assignment`` chooses on one row (scipy 1.17 scans the columns last to first
    and a tie takes the one scanned later; tests/test_csgh_robot.py holds it to that), with
    the same weight, float for float: ``alpha * value - beta * (to origin s + work s) / 60``."""
    px, py = pos
    best, best_w = 0, -math.inf
    for k, task in enumerate(tasks):
        ox, oy = task.origin
        w = alpha * task.value - beta * ((abs(px - ox) + abs(py - oy)) / v + task.work_s) / 60.0
        if w > best_w:
            best, best_w = k, w
    return best
