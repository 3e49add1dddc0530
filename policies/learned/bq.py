"""Policy ``bq``: the order, tote, hold and robot heads as choosers of the epoch pipeline.

The pipeline (:mod:`olsf.policies.pipeline`: C-SGH's active order pool, task list and
values) is shared with ``csgh``; its four choosers are learned heads here
(:mod:`olsf.policies.learned.head_choosers`, over the sessions of :class:`Heads`; composed
by :func:`olsf.policies.compose.compose`), each deciding on the remaining subproblem that
the shared feature module builds from the draft:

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
from pathlib import Path

import numpy as np

from olsf.features.observation import Observation
from olsf.policies.compose import compose
from olsf.policies.csgh_params import TUNED, Preset
from olsf.policies.learned.model_store import DEFAULT_STORE
from olsf.policies.learned.onnx_head import OnnxHead
from olsf.policies.pipeline import Epoch, EpochPipeline
from olsf.simulator.policy_protocol import DeadlineExceeded
from olsf.stages.spec import STAGE_NAMES, check_subset

MEMO_SIZE = 65_536
MEMOISED = ("tote", "hold")


class Heads:
    """The ONNX heads of one system for ``stages``, shared by the learned choosers of a policy."""

    def __init__(
        self,
        system: str | None = None,
        store: str | Path = DEFAULT_STORE,
        intra_op_threads: int = 1,
        stages: tuple[str, ...] = STAGE_NAMES,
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
        if epoch.deadline.expired():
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
        if epoch.deadline.expired():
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
        if epoch.deadline.expired():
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


def bq(
    system: str | None = None,
    *,
    store: str | Path = DEFAULT_STORE,
    intra_op_threads: int = 1,
    stages: tuple[str, ...] = STAGE_NAMES,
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
    params = params or TUNED
    heads = Heads(system, store, intra_op_threads, check_subset(stages) if stages else (), channel)
    return compose(name, params=params, heads=heads)
