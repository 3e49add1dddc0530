"""The one policy interface: ``decide(state, deadline) -> Decision``, and what a runner may ask more.

A heuristic, the exact solver, a neural pipeline and a remote service all implement
:class:`Policy`; which one runs is chosen once, when the policy object is built (by the
registry, :mod:`olsf.policies.registry`). The decision service needs two more things of a
policy that can overrun its deadline, and asks for them by these declared protocols, never
by probing attributes:

* :class:`Cancellable`: ``cancel()``, called from another thread when the deadline passed,
  stops the run in flight (it then raises :class:`DeadlineExceeded`);
* :class:`StageTimed`: ``last_timing``, seconds per stage of the last decision, reported in
  the decision's timing breakdown;
* :class:`StageLabelled`: ``last_parts``, what decided each stage of the last decision (a
  head, C-SGH's rule, a head then the rule), reported in the response's ``policy``.

And two to rebuild a warehouse from its log without deciding again (recovery, a second
service process catching up, a snapshot):

* :class:`Replayable`: ``replay(state, decision)`` moves the policy's memory as
  ``decide(state)`` did when it gave ``decision``; a policy without it is asked again;
* :class:`Remembering`: ``memory()`` and ``restore(memory)``, its memory as JSON data.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Protocol, runtime_checkable

from olsf.simulator.budget import Deadline
from olsf.simulator.domain import Decision, Instance
from olsf.simulator.state import WarehouseState


class DeadlineExceeded(RuntimeError):
    """A policy gave up because its deadline passed (or it was cancelled)."""


@runtime_checkable
class Policy(Protocol):
    name: str

    def reset(self, instance: Instance, seed: int) -> None:
        """Called once before an episode; a stochastic policy seeds its own generator here."""

    def decide(self, state: WarehouseState, deadline: Deadline | None = None) -> Decision:
        """Read the state (never mutate it) and return this epoch's decision.

        ``deadline`` (:mod:`olsf.simulator.budget`) is when the answer is due; None: no
        deadline. A policy that can check it raises :class:`DeadlineExceeded` when it passes;
        one whose decisions take bounded time (the heuristics) may ignore it.
        """


@runtime_checkable
class Cancellable(Protocol):
    def cancel(self) -> None:
        """Stop the decision in flight (thread-safe); it raises :class:`DeadlineExceeded`."""


@runtime_checkable
class StageTimed(Protocol):
    #: seconds spent per stage ("order", "tote", "hold", "robot") in the last ``decide``
    last_timing: Mapping[str, float]


@runtime_checkable
class StageLabelled(Protocol):
    #: what decided each stage ("order", "tote", "hold", "robot") in the last ``decide``
    last_parts: Mapping[str, str]


@runtime_checkable
class Replayable(Protocol):
    def replay(self, state: WarehouseState, decision: Decision) -> None:
        """Remember what ``decide(state)`` remembered when it answered ``decision``, without deciding."""


@runtime_checkable
class Remembering(Protocol):
    def memory(self) -> object:
        """What the policy remembers between epochs, as JSON data."""

    def restore(self, memory: object) -> None:
        """Remember ``memory`` (from :meth:`memory`, after ``reset`` for the same instance)."""
