"""The learned stages' choosers of the epoch pipeline: each a stage's stepped rows whose rows a head chooses.

They are the ``head`` part of each stage's spec (:mod:`olsf.policies.compose`); ``bq``
composes them over one :class:`~olsf.policies.learned.bq.Heads`, the ONNX sessions they
share. This module imports no onnxruntime: the specs it feeds are read by every pipeline,
C-SGH's included.
"""

from __future__ import annotations

import time
from collections.abc import Generator
from functools import partial
from typing import TYPE_CHECKING, Any, Generic, TypeVar

from olsf.features.actions import drive
from olsf.features.hold import HOLD
from olsf.features.observation import NO_ACTION
from olsf.policies.csgh import RULE_LABEL, CSGHOrder
from olsf.policies.learned.rows import HoldRows, OrderRows, RobotRows, ToteRows, transfers_in
from olsf.policies.pipeline import Demand, Epoch, ScoredMove
from olsf.simulator.domain import Instance
from olsf.simulator.policy_protocol import DeadlineExceeded
from olsf.simulator.state import StationState, ToteState

if TYPE_CHECKING:
    from olsf.policies.learned.bq import Heads


_RowsT = TypeVar("_RowsT", OrderRows, ToteRows, HoldRows, RobotRows)
_Answer = TypeVar("_Answer")


class _Learned(Generic[_RowsT]):
    """A stepped chooser (``rows``) whose rows a head chooses."""

    rows: _RowsT

    def __init__(self, rows: _RowsT, heads: Heads):
        self.rows, self.heads, self.stage = rows, heads, rows.stage

    def reset(self, instance: Instance, seed: int) -> None:
        self.rows.reset(instance, seed)
        self.heads.load(instance.system)

    def cancel(self) -> None:
        self.heads.cancel()

    def _answered(self, epoch: Epoch, steps: Generator[Any, Any, _Answer]) -> _Answer:
        return drive(steps, lambda sub: self.heads.choose(self.stage, sub, epoch))


#: the share of a decision's time left that the order head may spend (HeadOrder)
ORDER_SHARE = 0.5


class HeadOrder(_Learned[OrderRows]):
    """The order head, slot by slot. Under a deadline it may spend ``ORDER_SHARE`` of the
    time left; the slots still free then are opened by C-SGH's rule (``rest``), so that the
    stages after it get their time: the first decision of an L-15 shift opens 64 slots, a
    head run each, more than a 50 ms budget holds. The seconds the rule took are reported
    as the stage timing ``order_rule``, and the stage's part reads ``<head>+csgh-rule``.
    Without a deadline (the simulator, training) the head opens every slot."""

    def __init__(self, heads: Heads, rest: CSGHOrder):
        super().__init__(OrderRows(), heads)
        self.rest = rest

    def reset(self, instance: Instance, seed: int) -> None:
        super().reset(instance, seed)
        self.rest.reset(instance, seed)

    def open_orders(self, epoch: Epoch) -> None:
        due = epoch.deadline
        if not due.bounded:
            self._answered(epoch, self.rows.steps(epoch))
            return
        epoch.deadline = due.share(ORDER_SHARE)
        try:
            self._answered(epoch, self.rows.steps(epoch))
        except DeadlineExceeded:
            if due.expired():  # the decision's own deadline, not the stage's share
                raise
            epoch.deadline = due
            started = time.perf_counter()
            self.rest.open_orders(epoch)
            epoch.timing["order_rule"] = time.perf_counter() - started
            epoch.parts[self.stage] = f"{epoch.parts[self.stage]}+{RULE_LABEL}"
        finally:
            epoch.deadline = due


class HeadTote(_Learned[ToteRows]):
    def __init__(self, heads: Heads):
        super().__init__(ToteRows(), heads)
        self._ahead: tuple[Epoch | None, dict] = (None, {})  # the epoch whose answers ask_ahead holds

    def pick(self, epoch: Epoch, demand: Demand) -> ToteState | None:
        ahead_epoch, answers = self._ahead
        key = (demand.station.id, demand.sku)
        if ahead_epoch is epoch and key in answers:  # a SKU's first demand: asked ahead
            tid = answers[key]
        else:
            tid = self.heads.remembered(self._inputs(epoch, demand), epoch, lambda: self._chosen_id(epoch, demand))
        return None if tid is None else epoch.state.totes[tid]

    def ask_ahead(self, epoch: Epoch, demands: list[Demand]) -> None:
        """Answer ``demands`` (each SKU's first of the epoch: they share no tote) in one model
        run; :meth:`pick` then finds the answers."""
        questions = [(self._inputs(epoch, d), partial(self.rows.subproblem, epoch, d)) for d in demands]
        answers = self.heads.ask_ahead(self.stage, questions, epoch, lambda key: None if key == NO_ACTION else key)
        self._ahead = (epoch, {(d.station.id, d.sku): tid for d, tid in zip(demands, answers)})

    def _inputs(self, epoch: Epoch, demand: Demand) -> tuple:
        # The head's observation is a function of these inputs (tote homes and the layout are
        # fixed), and the same demand is asked every epoch until a robot is free: remembered
        # on them, a demand asked again skips its features as well as the model run.
        state = epoch.state
        return (
            "tote-inputs",
            demand.station.id,
            demand.sku,
            demand.gap,
            self.rows.later_units(epoch, demand.sku),
            tuple((tid, state.totes[tid].qty) for tid in demand.stored),
            tuple((t.id, t.station, t.qty) for t in transfers_in(demand)),
        )

    def _chosen_id(self, epoch: Epoch, demand: Demand) -> str | None:
        tote = self._answered(epoch, self.rows.steps(epoch, demand))
        return None if tote is None else tote.id


class HeadHold(_Learned[HoldRows]):
    def __init__(self, heads: Heads):
        super().__init__(HoldRows(), heads)
        self._ahead: tuple[Epoch | None, dict] = (None, {})  # the epoch whose answers ask_ahead holds

    def hold(self, epoch: Epoch, station: StationState, tote: ToteState) -> bool:
        ahead_epoch, answers = self._ahead
        if ahead_epoch is epoch and tote.id in answers:
            return answers[tote.id]
        return self._answered(epoch, self.rows.steps(epoch, station, tote))

    def ask_ahead(self, epoch: Epoch, leaving: list[tuple[StationState, ToteState]]) -> None:
        """Answer every leaving tote's question in one model run (no answer changes another's
        question: the hold stage moves nothing in the draft); :meth:`hold` then finds them."""
        subs = [self.rows.subproblem(epoch, station, tote) for station, tote in leaving]
        questions = [((self.stage, sub.inputs()), lambda sub=sub: sub) for sub in subs]
        answers = self.heads.ask_ahead(self.stage, questions, epoch, lambda key: key)  # as choose() remembers
        self._ahead = (epoch, {tote.id: key == HOLD for (_, tote), key in zip(leaving, answers)})


class HeadRobot(_Learned[RobotRows]):
    def __init__(self, heads: Heads):
        super().__init__(RobotRows(), heads)

    def assign(self, epoch: Epoch, robots: list[str], tasks: list[ScoredMove]) -> None:
        self._answered(epoch, self.rows.steps(epoch, robots, tasks))
