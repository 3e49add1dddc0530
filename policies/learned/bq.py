"""Policy ``bq``: the order, tote and robot heads in sequence, through onnxruntime.

The epoch loop is C-SGH's (its active order pool, its transfer-first and return/hold
rules, its task list); the three choices that C-SGH makes with hand-set scores are made by
the learned heads instead, each on the remaining subproblem that the shared feature
module builds from the decision draft:

* order head: for each station with free slots (by id), which pool order fills the next
  slot (a free slot is never left idle while orders wait);
* tote head: for each uncovered SKU demand, which stored tote to fetch (a spare tote at
  another station still goes first, as in C-SGH);
* robot head: the idle robots' next trips over the task list, stop by stop, the robot with
  the earliest clock first, up to ``capacity`` pickups each (one trip per epoch, so that
  robots freed soon can take the rest).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from olsf.features import NO_ACTION
from olsf.features.online import (
    LiveMove,
    order_subproblem,
    robot_subproblem,
    tote_subproblem,
    waiting_demand,
)
from olsf.policies.csgh import CSGHPolicy
from olsf.policies.learned.model_store import DEFAULT_STORE
from olsf.policies.learned.onnx_head import OnnxHead
from olsf.simulator.domain import Decision, Instance, Stop
from olsf.simulator.draft import DecisionDraft
from olsf.simulator.state import StationState, WarehouseState

STAGES = ("order", "tote", "robot")
TOTE_MEMO_SIZE = 65_536


class BQPolicy(CSGHPolicy):
    name = "bq"

    def __init__(self, system: str | None = None, store: str | Path = DEFAULT_STORE, intra_op_threads: int = 1):
        super().__init__()
        self.store, self.threads = store, intra_op_threads
        self.models: dict[str, OnnxHead] = {}
        self.system: str | None = None
        self.last_timing: dict[str, float] = {}
        self._deadline: float | None = None
        self._tote_memo: dict[tuple, object] = {}
        if system is not None:
            self._load(system)

    def _load(self, system: str) -> None:
        if system != self.system:
            self.models = {s: OnnxHead.load(self.store, system, s, intra_op_threads=self.threads) for s in STAGES}
            self.system = system

    def reset(self, instance: Instance, seed: int) -> None:
        super().reset(instance, seed)
        self._tote_memo = {}
        self._load(instance.system)

    def cancel(self) -> None:
        for model in self.models.values():
            model.cancel()

    def decide(self, state: WarehouseState, deadline: float | None = None) -> Decision:
        self._deadline = deadline
        self.last_timing = dict.fromkeys(STAGES, 0.0)
        return super().decide(state)

    def _choose(self, stage: str, sub) -> object:
        """One step of a head on ``sub``: the key of the chosen row."""
        obs = sub.observe(self.models[stage].k)
        valid = np.flatnonzero(obs.mask)
        if len(valid) == 1:
            return obs.keys[valid[0]]
        started = time.perf_counter()
        logp = self.models[stage].log_probs(obs, self._deadline)
        self.last_timing[stage] += time.perf_counter() - started
        return obs.keys[int(np.argmax(logp))]

    # ---------------------------------------------------------- order head

    def _open_orders(self, draft: DecisionDraft, pool: list) -> list:
        state = draft.state
        free = [s for s in sorted(state.stations.values(), key=lambda s: s.id) if draft.free_slots(s) > 0]
        for k, station in enumerate(free):
            if not pool:
                break
            by_id = {o.id: o for o in pool}
            sub = order_subproblem(draft, station, pool, [draft.free_slots(s) for s in free[k + 1 :]])
            while sub.slots_left > 0 and not sub.done:
                key = self._choose("order", sub)
                if key == NO_ACTION:
                    break
                sub.apply(key)
                draft.open(key, station.id)
                pool.remove(by_id[key])
        return pool

    # ----------------------------------------------------------- tote head

    def _pick_tote(self, draft, station: StationState, sku: str, gap: int, spare, used):
        state = draft.state
        for tote in spare:  # C-SGH's rule: a spare tote elsewhere that covers the gap goes first
            if tote.id not in used and tote.station != station.id and tote.qty >= gap:
                return tote
        candidates = [tid for tid in draft.available(sku) if tid not in used]
        if not candidates:
            return None
        # The head is a pure function of this subproblem, and an unserved demand asks the
        # same question epoch after epoch until a robot is free: remember the answers.
        later = self._waiting.get(sku, 0)
        memo_key = (station.id, sku, gap, later, tuple((tid, state.totes[tid].qty) for tid in candidates))
        key = self._tote_memo.get(memo_key)
        if key is None:
            key = self._choose("tote", tote_subproblem(draft, station, sku, gap, candidates, later))
            if len(self._tote_memo) >= TOTE_MEMO_SIZE:
                self._tote_memo.clear()
            self._tote_memo[memo_key] = key
        return None if key == NO_ACTION else state.totes[key]

    def _tasks(self, draft: DecisionDraft, pool_demand: dict[str, int]):
        self._waiting = waiting_demand(draft)
        return super()._tasks(draft, pool_demand)

    # ---------------------------------------------------------- robot head

    def _assign(self, draft: DecisionDraft, robots: list[str], tasks: list) -> None:
        online = [LiveMove(draft.state, t.tote, t.dest, existing=t.existing) for t in tasks]
        sub = robot_subproblem(draft, robots, online)
        while not sub.done:
            sub.apply(self._choose("robot", sub))
        for rid, route in sub.routes.items():
            if not route:
                continue
            for action, i in route:
                if action == "P" and not online[i].existing:
                    draft.move(online[i].tote.id, online[i].dest)
            stops = [
                Stop("load", online[i].tote.id, online[i].origin_place)
                if a == "P"
                else Stop("unload", online[i].tote.id, online[i].dest_place)
                for a, i in route
            ]
            draft.plan(rid, stops)
