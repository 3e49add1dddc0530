"""``cpsat-rh``: a rolling-horizon optimizer policy, what a user would try instead of learning.

At every decision epoch it solves the stage problems of the current state with CP-SAT,
each within ``time_limit_s``, and acts on the result:

1. order: the first ``pool`` pending orders in line into the free slots, fewest SKUs new to
   a station (a SKU already on a tote there, or needed by its open orders, is free);
   as many orders open as there are free slots; earlier orders break ties;
2. tote: every uncovered SKU demand, up to each station's buffer room, by the tote stage
   model (fewest tote uses, then robot seconds) over the stored totes and the totes other
   stations no longer need; totes nobody needs go home;
3. robot: the moves waiting for a robot and the idle robots, by the robot stage model
   (least makespan under the capacity limit), hinted with the best stage heuristic.

Trivial problems (one robot and one move, fewer pending orders than free slots) skip the
solver. When a solve finds nothing in time, the stage's hint (a heuristic) is used.
"""

from __future__ import annotations

import time

from ortools.sat.python import cp_model

from olsf.simulator.budget import Deadline
from olsf.simulator.domain import STORAGE, Decision, Instance, Stop
from olsf.simulator.draft import DecisionDraft
from olsf.simulator.routing import place_time_s
from olsf.simulator.state import WarehouseState, fcfs_key
from olsf.stages import cpsat, robot_stage, tote_stage
from olsf.stages.problems import RobotStageInput, RobotTask, StageTote, ToteStageInput, round_trip_s


class CpSatRollingPolicy:
    name = "cpsat-rh"

    def __init__(self, time_limit_s: float = 0.05, pool: int = 30):
        self.time_limit_s = time_limit_s
        self.pool = pool

    def reset(self, instance: Instance, seed: int) -> None:
        self._instance = instance
        self._seed = seed

    def decide(self, state: WarehouseState, deadline: Deadline | None = None) -> Decision:
        draft = DecisionDraft(state)
        self._open_orders(draft)
        self._send_totes(draft)
        self._plan_robots(draft)
        return draft.decision()

    # ------------------------------------------------------------ order

    def _open_orders(self, draft: DecisionDraft) -> None:
        state = draft.state
        free = {s.id: draft.free_slots(s) for s in state.stations.values() if draft.free_slots(s) > 0}
        pool = sorted(draft.pending_orders(), key=fcfs_key)[: self.pool]
        if not free or not pool:
            return
        if len(pool) <= 1 or (len(free) == 1 and len(pool) <= sum(free.values())):
            station = next(iter(free))
            for order in pool[: free[station]]:
                draft.open(order.id, station)
            return
        known = {
            sid: draft.supplied_skus(state.stations[sid]) | {k for k, v in state.stations[sid].need.items() if v > 0}
            for sid in free
        }
        started = time.perf_counter()
        m = cp_model.CpModel()
        x = {(o.id, s): m.new_bool_var("") for o in pool for s in free}
        for o in pool:
            m.add_at_most_one(x[o.id, s] for s in free)
        for s, slots in free.items():
            m.add(sum(x[o.id, s] for o in pool) <= slots)
        m.add(sum(x.values()) == min(len(pool), sum(free.values())))
        new = []
        for s in free:
            for sku in {k for o in pool for k in o.remaining} - known[s]:
                y = m.new_bool_var("")
                new.append(y)
                for o in pool:
                    if sku in o.remaining:
                        m.add_implication(x[o.id, s], y)
        m.minimize(1000 * sum(new) + sum(rank * x[o.id, s] for rank, o in enumerate(pool) for s in free))
        solver, status = cpsat.solve(m, self.time_limit_s, started, seed=self._seed)
        if status in ("OPTIMAL", "FEASIBLE"):
            for (oid, s), var in x.items():
                if solver.Value(var):
                    draft.open(oid, s)
        else:  # nothing in time: first come, first served
            for order in pool:
                sid = next((s for s in free if draft.free_slots(state.stations[s]) > 0), None)
                if sid is None:
                    break
                draft.open(order.id, sid)

    # ------------------------------------------------------------ tote

    def _send_totes(self, draft: DecisionDraft) -> None:
        state = draft.state
        spare = [t for s in state.stations.values() for t in draft.leaving_candidates(s) if t.qty > 0]
        bins, wanted = [], set[str]()
        for station in state.stations.values():
            room = draft.buffer_room(station)
            needs = sorted(draft.uncovered(station).items())[: max(room, 0)]
            if needs:
                bins.append(((station.id, 0), tuple(needs)))
                wanted.update(sku for sku, _ in needs)
        if bins:
            points = {s.id: s.spec.point for s in state.stations.values()}
            totes = []
            for sku in sorted(wanted):
                for tid in draft.available(sku):
                    tote = state.totes[tid]
                    totes.append(
                        StageTote(
                            tid,
                            sku,
                            tote.qty,
                            {s: round_trip_s(self._instance, tote.home, p) for s, p in points.items()},
                        )
                    )
            for tote in spare:  # a transfer: one journey instead of a return and a retrieval
                if tote.sku in wanted:
                    here = state.totes[tote.id]
                    totes.append(StageTote(tote.id, tote.sku, here.qty, dict.fromkeys(points, 0.0)))
            inp = ToteStageInput(tuple(bins), tuple(totes))
            result = tote_stage.solve_exact(inp, self.time_limit_s)
            if result.objective is None:  # stock short (other stations hold it): serve what we can
                result = _serve_what_we_can(inp)
            for b, tid, _ in sorted({(b, tid, 0) for b, tid, _ in result.solution["uses"]}):
                if tid not in draft.reserved:
                    draft.move(tid, b[0])
        for station in state.stations.values():
            for tote in draft.leaving_candidates(station):
                draft.move(tote.id, STORAGE)

    # ------------------------------------------------------------ robot

    def _plan_robots(self, draft: DecisionDraft) -> None:
        state = draft.state
        robots = draft.idle_robots()
        moves = list(draft.waiting_moves.values())
        if not robots or not moves:
            return
        tasks, places = [], []
        for move in moves:
            origin, dest = draft.endpoints(move)
            tasks.append(
                RobotTask(
                    move.tote,
                    state.point_of(origin),
                    place_time_s(state, origin),
                    state.point_of(dest),
                    place_time_s(state, dest),
                )
            )
            places.append((origin, dest))
        inp = RobotStageInput(
            tuple(tasks),
            tuple((r, state.robots[r].pos) for r in robots),
            state.instance.robot_model.capacity,
            state.instance.robot_model.v_floor_mps,
        )
        if len(tasks) == 1 and len(robots) == 1:
            result = robot_stage.solve_csgh(inp)
        else:
            result = robot_stage.solve_circuit(inp, self.time_limit_s)  # the model its golden trace was recorded with
        for rid, route in result.solution.items():
            if route:
                stops = [
                    Stop("load" if a == "P" else "unload", tasks[k].tote, places[k][0 if a == "P" else 1])
                    for a, k in route
                ]
                draft.plan(rid, stops)


def _serve_what_we_can(inp: ToteStageInput):
    """Cut each demand down to the stock on offer, then solve that."""
    stock: dict[str, int] = {}
    for t in inp.totes:
        stock[t.sku] = stock.get(t.sku, 0) + t.qty
    bins = []
    for b, lines in inp.bins:
        kept = []
        for sku, units in lines:
            take = min(units, stock.get(sku, 0))
            if take > 0:
                kept.append((sku, take))
                stock[sku] -= take
        if kept:
            bins.append((b, tuple(kept)))
    return tote_stage.solve_csgh(ToteStageInput(tuple(bins), inp.totes))
