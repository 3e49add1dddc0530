"""Policy ``bq``: the order, tote and robot heads as choosers of the epoch pipeline.

The pipeline (:mod:`olsf.policies.pipeline`: C-SGH's active order pool, task list and
values) is shared with ``csgh``; three of its four choosers are learned heads here, each
deciding on the remaining subproblem that the shared feature module builds from the draft,
and the hold chooser is C-SGH's rule:

* order head: for each station with free slots (by id), which pool order fills the next
  slot (a free slot is never left idle while orders wait);
* tote head: for each uncovered SKU demand, which stored tote to fetch (a spare tote at
  another station that covers the demand still goes first, as in C-SGH);
* robot head: the idle robots' next trips over the task list, stop by stop, the robot with
  the earliest clock first, up to ``capacity`` pickups each (one trip per epoch, so that
  robots freed soon can take the rest).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from olsf.features.actions import drive
from olsf.policies.csgh import CSGHHold, CSGHOrder, CSGHRobot, CSGHTote
from olsf.policies.csgh_params import TUNED, Preset
from olsf.policies.learned.model_store import DEFAULT_STORE
from olsf.policies.learned.onnx_head import OnnxHead
from olsf.policies.learned.rows import OrderRows, RobotRows, ToteRows
from olsf.policies.pipeline import Demand, Epoch, EpochPipeline, ScoredMove, covering_transfer
from olsf.simulator.domain import Instance
from olsf.simulator.state import ToteState

STAGES = ("order", "tote", "robot")
TOTE_MEMO_SIZE = 65_536


class Heads:
    """The three ONNX heads of one system, shared by the learned choosers of a policy."""

    def __init__(self, system: str | None = None, store: str | Path = DEFAULT_STORE, intra_op_threads: int = 1):
        self.store, self.threads = store, intra_op_threads
        self.models: dict[str, OnnxHead] = {}
        self.system: str | None = None
        if system is not None:
            self.load(system)

    def load(self, system: str) -> None:
        if system != self.system:
            self.models = {s: OnnxHead.load(self.store, system, s, intra_op_threads=self.threads) for s in STAGES}
            self.system = system

    def cancel(self) -> None:
        for model in self.models.values():
            model.cancel()

    def choose(self, stage: str, sub, epoch: Epoch) -> object:
        """One step of a head on ``sub``: the key of the chosen row (timed into ``epoch.timing``)."""
        obs = sub.observe(self.models[stage].k)
        valid = np.flatnonzero(obs.mask)
        if len(valid) == 1:
            return obs.keys[valid[0]]
        started = time.perf_counter()
        logp = self.models[stage].log_probs(obs, epoch.deadline)
        epoch.timing[stage] += time.perf_counter() - started
        return obs.keys[int(np.argmax(logp))]


class _Learned:
    """A stepped chooser (``rows``) whose rows a head chooses."""

    def __init__(self, rows, heads: Heads):
        self.rows, self.heads, self.stage = rows, heads, rows.stage

    def reset(self, instance: Instance, seed: int) -> None:
        self.rows.reset(instance, seed)
        self.heads.load(instance.system)

    def cancel(self) -> None:
        self.heads.cancel()

    def _answered(self, epoch: Epoch, steps):
        return drive(steps, lambda sub: self.heads.choose(self.stage, sub, epoch))


class HeadOrder(_Learned):
    def __init__(self, heads: Heads):
        super().__init__(OrderRows(), heads)

    def open_orders(self, epoch: Epoch) -> None:
        self._answered(epoch, self.rows.steps(epoch))


class HeadTote(_Learned):
    def __init__(self, heads: Heads):
        super().__init__(ToteRows(), heads)

    def reset(self, instance: Instance, seed: int) -> None:
        super().reset(instance, seed)
        self._memo: dict[tuple, ToteState | None] = {}

    def pick(self, epoch: Epoch, demand: Demand) -> ToteState | None:
        transfer = covering_transfer(demand)
        if transfer is not None or not demand.stored:
            return transfer
        # The head is a pure function of this subproblem, and an unserved demand asks the
        # same question epoch after epoch until a robot is free: remember the answers.
        state = epoch.state
        later = self.rows.later_units(epoch, demand.sku)
        memo_key = (
            demand.station.id,
            demand.sku,
            demand.gap,
            later,
            tuple((t, state.totes[t].qty) for t in demand.stored),
        )
        if memo_key not in self._memo:
            if len(self._memo) >= TOTE_MEMO_SIZE:
                self._memo.clear()
            self._memo[memo_key] = self._answered(epoch, self.rows.steps(epoch, demand))
        return self._memo[memo_key]


class HeadRobot(_Learned):
    def __init__(self, heads: Heads):
        super().__init__(RobotRows(), heads)

    def assign(self, epoch: Epoch, robots: list[str], tasks: list[ScoredMove]) -> None:
        self._answered(epoch, self.rows.steps(epoch, robots, tasks))


def bq(
    system: str | None = None,
    *,
    store: str | Path = DEFAULT_STORE,
    intra_op_threads: int = 1,
    stages: tuple[str, ...] = STAGES,
    params: Preset | None = None,
    name: str = "bq",
) -> EpochPipeline:
    """The learned heads for ``stages`` (all three by default), C-SGH's choosers for the rest;
    the pool, task values and hold rule on ``params`` (default: C-SGH's tuned setting).

    ``system`` given, the heads load now (a missing model fails here); else at ``reset``.
    """
    params = params or TUNED
    heads = Heads(system, store, intra_op_threads)
    return EpochPipeline(
        name,
        order=HeadOrder(heads) if "order" in stages else CSGHOrder(params),
        tote=HeadTote(heads) if "tote" in stages else CSGHTote(params),
        hold=CSGHHold(params),
        robot=HeadRobot(heads) if "robot" in stages else CSGHRobot(params),
        params=params,
    )
