"""A warehouse's first decision, made at its registration.

The first decision of a shift is a policy's heaviest (every slot free, every robot idle:
at L-15 ``bq-order`` opens 64 orders, one order-head run each, about 170 ms on 2 cores)
and it is known from the registration alone: the state it is made in is the registered
one. So it is made then, in the decision slot as any other, and kept. The first assign
uses it only when it would decide in that same state: no event reported since the
registration and none in the assign, and the clock where it was. The decision is then
the one the primary would have made at the assign, byte for byte, and its memory moved
as deciding moves it; otherwise the primary's memory is put back as it was before and it
decides as usual.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass

from olsf.service.fallback import Policies
from olsf.service.live_state import LiveState
from olsf.service.watchdog import Watchdog
from olsf.simulator.budget import Deadline
from olsf.simulator.domain import Decision
from olsf.simulator.feasibility import check
from olsf.simulator.policy_protocol import Remembering

log = logging.getLogger("olsf.service")

#: the most a registration spends on its first decision (a policy that can be stopped is)
AHEAD_LIMIT_S = 2.0


@dataclass(frozen=True, slots=True)
class DecidedAhead:
    log_length: int  # the warehouse's log entries when it was decided
    now: float  # the state's clock then
    decision: Decision
    memory_before: object  # the primary's memory before it decided (JSON data)
    seconds: float  # how long it took, at the registration
    stage_seconds: Mapping[str, float]  # the primary's per-stage timing of it
    parts: Mapping[str, str]  # what decided each stage of it (Policies.primary_parts)

    def fits(self, log_length: int, now: float, events_in_request: int) -> bool:
        """Whether the assign would decide in the state this was decided in."""
        return events_in_request == 0 and log_length == self.log_length and now == self.now


def decide_ahead(
    policies: Policies, state: LiveState, log_length: int, slot: threading.BoundedSemaphore, watchdog: Watchdog
) -> DecidedAhead | None:
    """The primary's decision in ``state``, or None where there is none to keep: no order
    waiting, no primary, a primary whose memory cannot be put back, or one that failed or
    ran past the limit (its memory then put back)."""
    primary = policies.primary
    if primary is None or not isinstance(primary, Remembering) or not state.pending:
        return None  # (no order registered: the orders come with the first assign)
    memory = primary.memory()
    t = time.perf_counter()
    deadline = Deadline.within(AHEAD_LIMIT_S)
    token = watchdog.arm(deadline, policies.cancel)
    try:
        with slot:
            decision = policies.decide_primary(state, deadline)
        check(state, decision)
    except Exception as exc:  # a deadline, an infeasible decision, a model error: the first assign decides as usual
        primary.restore(memory)
        log.info("the first decision was not made at registration (%s: %s)", type(exc).__name__, exc)
        return None
    finally:
        watchdog.disarm(token)
    seconds = time.perf_counter() - t
    return DecidedAhead(
        log_length, state.now, decision, memory, seconds, dict(policies.primary_timing()), policies.primary_parts()
    )


def put_back(policies: Policies, ahead: DecidedAhead) -> None:
    """Undo what deciding ahead did to the primary's memory (the decision is not used)."""
    if isinstance(policies.primary, Remembering):
        policies.primary.restore(ahead.memory_before)
