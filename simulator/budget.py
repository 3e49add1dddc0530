"""A decision's time budget: one :class:`Deadline` type on one clock, ``time.monotonic``.

Budgets arrive in several units (an assign request's ``deadline_ms``, the service's
default, the order head's share of what is left, the limit of a decision made ahead) and
are checked in several layers (the pipeline's choosers, the heads between questions, every
model run, the service's watchdog). They all pass and check this one type, so no layer
converts milliseconds or compares instants of another clock. ``NO_DEADLINE`` is no
deadline (the simulator, training, a replay); the policy protocol also takes ``None`` for
it, so a caller without a budget passes nothing.

Two clocks, each for one thing: a deadline is an instant on ``time.monotonic`` (the
watchdog sleeps until it); a timing (``timing_ms`` of a response, ``last_timing`` of a
policy) is a duration measured with ``time.perf_counter``, which is never compared with a
deadline. A test with a fake clock gives it to the deadline (``clock=``), and every check
of that deadline reads it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

Clock = Callable[[], float]


@dataclass(frozen=True, slots=True)
class Deadline:
    """The instant ``instant`` on ``clock`` (seconds) by which an answer is due; ``inf``: none
    (``NO_DEADLINE``). ``Deadline(instant, clock)`` is due at a reading of ``clock``."""

    instant: float
    clock: Clock = time.monotonic

    @classmethod
    def within(cls, seconds: float, clock: Clock = time.monotonic) -> Deadline:
        """Due ``seconds`` from now."""
        return cls(clock() + seconds, clock)

    @property
    def bounded(self) -> bool:
        """Whether there is a deadline at all."""
        return self.instant != math.inf

    def left(self) -> float:
        """Seconds until it is due (0 once it passed; ``inf`` without a deadline)."""
        if not self.bounded:
            return math.inf
        return max(self.instant - self.clock(), 0.0)

    def expired(self) -> bool:
        """Whether it is due already (the clock read once)."""
        return self.bounded and self.clock() >= self.instant

    def share(self, fraction: float) -> Deadline:
        """A deadline ``fraction`` of the time left from now (no deadline stays none)."""
        if not self.bounded:
            return self
        now = self.clock()
        return Deadline(now + fraction * max(self.instant - now, 0.0), self.clock)

    def earlier(self, seconds: float) -> Deadline:
        """This deadline, ``seconds`` sooner (what a caller keeps back for itself)."""
        return self if not self.bounded else Deadline(self.instant - seconds, self.clock)


#: no deadline: never expires, ``left()`` is infinite
NO_DEADLINE = Deadline(math.inf)
