"""Policy ``bq``: the order, tote, hold and robot heads as choosers of the epoch pipeline.

The pipeline (:mod:`olsf.policies.pipeline`: C-SGH's active order pool, task list and
values) is shared with ``csgh``; its four choosers are learned heads here, each deciding on
the remaining subproblem that the shared feature module builds from the draft:

* order head: which (pool order, station with free slots) pair fills the next slot (a free
  slot is never left idle while orders wait);
* tote head: for each uncovered SKU demand, which stored tote to fetch or which spare tote
  at another station to transfer;
* hold head: for each tote no open order needs, keep it at its station or send it home;
* robot head: the idle robots' next trips over the task list, stop by stop, the robot with
  the earliest clock first, up to ``capacity`` pickups each (one trip per epoch, so that
  robots freed soon can take the rest).

A head is a pure function of what it sees, and the tote and hold stages ask the same
questions epoch after epoch until a robot is free: answers are memoised on the observation.
The questions of an epoch that no other answer changes are asked ahead, in one model run
(:class:`~olsf.policies.pipeline.AsksAhead`).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from functools import partial
from pathlib import Path

import numpy as np

from olsf.features.actions import drive
from olsf.features.hold import HOLD
from olsf.features.observation import NO_ACTION, Observation
from olsf.policies.csgh import CSGHHold, CSGHOrder, CSGHRobot, CSGHTote
from olsf.policies.csgh_params import TUNED, Preset
from olsf.policies.learned.model_store import DEFAULT_STORE
from olsf.policies.learned.onnx_head import OnnxHead
from olsf.policies.learned.rows import HoldRows, OrderRows, RobotRows, ToteRows, transfers_in
from olsf.policies.pipeline import Demand, Epoch, EpochPipeline, ScoredMove
from olsf.simulator.domain import Instance
from olsf.simulator.policy_protocol import DeadlineExceeded
from olsf.simulator.state import StationState, ToteState

STAGES = ("order", "tote", "hold", "robot")
#: the share of a decision's time left that the order head may spend (HeadOrder)
ORDER_SHARE = 0.5
MEMO_SIZE = 65_536
MEMOISED = ("tote", "hold")


class Heads:
    """The ONNX heads of one system for ``stages``, shared by the learned choosers of a policy."""

    def __init__(
        self,
        system: str | None = None,
        store: str | Path = DEFAULT_STORE,
        intra_op_threads: int = 1,
        stages: tuple[str, ...] = STAGES,
        channel: str = "current",
    ):
        self.store, self.threads, self.stages, self.channel = store, intra_op_threads, stages, channel
        self.models: dict[str, OnnxHead] = {}
        self.system: str | None = None
        self._memo: dict[tuple, object] = {}
        if system is not None:
            self.load(system)

    def load(self, system: str) -> None:
        if system != self.system:
            self.models = {
                s: OnnxHead.load(self.store, system, s, channel=self.channel, intra_op_threads=self.threads)
                for s in self.stages
            }
            self.system = system
        self._memo = {}

    def cancel(self) -> None:
        for model in self.models.values():
            model.cancel()

    def remembered(self, inputs: tuple, epoch: Epoch, answer) -> object:
        """``answer()``, remembered on ``inputs`` that fix the question (the deadline checked first)."""
        if epoch.deadline is not None and time.monotonic() >= epoch.deadline:
            raise DeadlineExceeded("deadline passed between questions")
        if inputs in self._memo:
            return self._memo[inputs]
        value = answer()
        self._remember(inputs, value)
        return value

    def _remember(self, key: tuple, value: object) -> None:
        if len(self._memo) >= MEMO_SIZE:
            self._memo.clear()
        self._memo[key] = value

    def ask_ahead(self, stage: str, questions: Sequence[tuple[tuple, Callable]], epoch: Epoch, value: Callable) -> list:
        """The answers to the ``(inputs, subproblem())`` questions, those not remembered yet
        in one batched model run: ``value(chosen key)``, or None where ``subproblem()`` is
        None (it asks nothing). Each is remembered on its inputs. The questions must not
        depend on each other's answers."""
        if epoch.deadline is not None and time.monotonic() >= epoch.deadline:
            raise DeadlineExceeded("deadline passed between questions")
        answers: list = [None] * len(questions)
        asked: dict[tuple, tuple[Observation, list[int]]] = {}  # inputs -> observation, the questions asking it
        for i, (inputs, subproblem) in enumerate(questions):
            if inputs in self._memo:
                answers[i] = self._memo[inputs]
            elif inputs in asked:
                asked[inputs][1].append(i)
            elif (sub := subproblem()) is None:
                self._remember(inputs, None)
            else:
                obs = sub.observe(self.models[stage].k)
                valid = np.flatnonzero(obs.mask)
                if len(valid) == 1:
                    answers[i] = value(obs.keys[valid[0]])
                    self._remember(inputs, answers[i])
                else:
                    asked[inputs] = (obs, [i])
        if asked:
            started = time.perf_counter()
            logps = self.models[stage].log_probs_many([obs for obs, _ in asked.values()], epoch.deadline)
            epoch.timing[stage] += time.perf_counter() - started
            for (inputs, (obs, asking)), logp in zip(asked.items(), logps):
                answer = value(obs.keys[int(np.argmax(logp))])
                self._remember(inputs, answer)
                for i in asking:
                    answers[i] = answer
        return answers

    def choose(self, stage: str, sub, epoch: Epoch) -> object:
        """One step of a head on ``sub``: the key of the chosen row (timed into ``epoch.timing``).

        Raises DeadlineExceeded once ``epoch.deadline`` has passed, before the features are
        built: between questions (memoised or not) as well as during a model run. A
        subproblem with ``inputs()`` (the values its observation is a function of) is
        remembered on them, before any feature is built."""
        inputs = getattr(sub, "inputs", None)
        if inputs is not None:
            return self.remembered((stage, inputs()), epoch, lambda: self._choose(stage, sub, epoch))
        return self._choose(stage, sub, epoch)

    def _choose(self, stage: str, sub, epoch: Epoch) -> object:
        if epoch.deadline is not None and time.monotonic() >= epoch.deadline:
            raise DeadlineExceeded("deadline passed between questions")
        obs = sub.observe(self.models[stage].k)
        valid = np.flatnonzero(obs.mask)
        if len(valid) == 1:
            return obs.keys[valid[0]]
        memo_key = None
        if stage in MEMOISED:
            memo_key = (stage, obs.cont.tobytes(), obs.kind.tobytes(), obs.mask.tobytes())
            if memo_key in self._memo:
                return obs.keys[self._memo[memo_key]]
        started = time.perf_counter()
        logp = self.models[stage].log_probs(obs, epoch.deadline)
        epoch.timing[stage] += time.perf_counter() - started
        row = int(np.argmax(logp))
        if memo_key is not None:
            self._remember(memo_key, row)
        return obs.keys[row]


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
    """The order head, slot by slot. Under a deadline it may spend ``ORDER_SHARE`` of the
    time left; the slots still free then are opened by C-SGH's rule (``rest``), so that the
    stages after it get their time: the first decision of an L-15 shift opens 64 slots, a
    head run each, more than a 50 ms budget holds. The seconds the rule took are reported
    as the stage timing ``order_rule``. Without a deadline (the simulator, training) the
    head opens every slot."""

    def __init__(self, heads: Heads, rest: CSGHOrder):
        super().__init__(OrderRows(), heads)
        self.rest = rest

    def reset(self, instance: Instance, seed: int) -> None:
        super().reset(instance, seed)
        self.rest.reset(instance, seed)

    def open_orders(self, epoch: Epoch) -> None:
        due = epoch.deadline
        if due is None:
            self._answered(epoch, self.rows.steps(epoch))
            return
        now = time.monotonic()
        epoch.deadline = now + ORDER_SHARE * max(due - now, 0.0)
        try:
            self._answered(epoch, self.rows.steps(epoch))
        except DeadlineExceeded:
            if time.monotonic() >= due:  # the decision's own deadline, not the stage's share
                raise
            epoch.deadline = due
            started = time.perf_counter()
            self.rest.open_orders(epoch)
            epoch.timing["order_rule"] = time.perf_counter() - started
        finally:
            epoch.deadline = due


class HeadTote(_Learned):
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


class HeadHold(_Learned):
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
    channel: str = "current",
) -> EpochPipeline:
    """The learned heads for ``stages`` (all four by default), C-SGH's choosers for the rest;
    the pool and task values on ``params`` (default: C-SGH's tuned setting). ``channel``:
    which of the store's pointers names the heads (``current``: the imitation-learned ones;
    ``mappo`` / ``ippo``: the coordination trainers').

    ``system`` given, the heads load now (a missing model fails here); else at ``reset``.
    """
    unknown = set(stages) - set(STAGES)
    if unknown:
        raise ValueError(f"unknown stage(s) {', '.join(sorted(unknown))}; known: {', '.join(STAGES)}")
    params = params or TUNED
    heads = Heads(system, store, intra_op_threads, tuple(s for s in STAGES if s in stages), channel)
    return EpochPipeline(
        name,
        order=HeadOrder(heads, CSGHOrder(params)) if "order" in stages else CSGHOrder(params),
        tote=HeadTote(heads) if "tote" in stages else CSGHTote(params),
        hold=HeadHold(heads) if "hold" in stages else CSGHHold(params),
        robot=HeadRobot(heads) if "robot" in stages else CSGHRobot(params),
        params=params,
    )
