"""One decision within its budget: the primary under a deadline, else C-SGH's answer.

A pure function of the policies, the state and the budget (no warehouse, store or metric
here): the service counts the outcome and applies the decision. The primary's deadline
keeps back what the fallback needs, so that a primary stopped at it still leaves C-SGH
time to answer within the budget: 1.5 times C-SGH's last time in this warehouse and 2 ms
(its time varies from epoch to epoch), at most half the budget; before it was measured,
half for the first decision (every slot free: C-SGH's heaviest) and a fifth after.

A primary that finishes late with a valid decision is used as it is (reason ``late``):
recomputing it with the fallback could only answer later still. One stopped at its
deadline, failing, or answering infeasibly is replaced by C-SGH's answer, with the reason.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Literal

from olsf.service.fallback import DEADLINE_ERRORS, FALLBACK, Policies
from olsf.service.live_state import LiveState
from olsf.service.schemas import FallbackReason
from olsf.service.watchdog import Watchdog
from olsf.simulator.budget import Deadline
from olsf.simulator.domain import Decision
from olsf.simulator.feasibility import InfeasibleDecision, check
from olsf.stages.spec import STAGE_NAMES

log = logging.getLogger("olsf.service")

#: why the primary's decision was not used, or ``late``: it was, past its deadline
Reason = FallbackReason | Literal["late"]

#: the primary's stage timings a response reports (seconds; ``order_rule``: C-SGH's rule
#: opened the slots the order head had no time for)
REPORTED_TIMINGS = (*STAGE_NAMES, "order_rule")


@dataclass(frozen=True, slots=True)
class Decided:
    decision: Decision
    source: Literal["primary", "fallback"]
    reason: Reason | None
    parts: Mapping[str, str]  # what decided each stage
    fallback_s: float | None = None  # C-SGH's time, where it answered (the next budget's reserve)


def reserve_s(budget_s: float, fallback_s: float | None, first: bool) -> float:
    """The seconds of ``budget_s`` kept back for the fallback (module docstring)."""
    if fallback_s is not None:
        return min(0.5 * budget_s, 1.5 * fallback_s + 0.002)
    return 0.5 * budget_s if first else 0.2 * budget_s


def decide_within(
    policies: Policies,
    state: LiveState,
    budget: Deadline,
    timing: dict[str, float],
    *,
    fallback_s: float | None,
    first: bool,
    watchdog: Watchdog,
    where: str,
) -> Decided:
    """The decision in ``state`` by ``budget``; ``timing`` gets the seconds of each step.
    ``fallback_s``: C-SGH's last time here; ``first``: no decision made here yet; ``where``:
    the warehouse, for the log."""
    t = time.perf_counter()
    decision: Decision | None = None
    reason: Reason | None = "model-missing"
    if policies.primary is not None:
        deadline = budget.earlier(reserve_s(budget.left(), fallback_s, first))
        decision, reason = _primary(policies, state, deadline, watchdog, where)
        stages = policies.primary_timing()
        timing.update({stage: stages[stage] for stage in REPORTED_TIMINGS if stage in stages})
    timing["policy"] = time.perf_counter() - t
    if decision is not None and reason in (None, "late"):
        return Decided(decision, "primary", reason, policies.primary_parts())
    t = time.perf_counter()
    decision = policies.fallback.decide(state)
    timing["fallback"] = took = time.perf_counter() - t
    return Decided(decision, "fallback", reason, dict.fromkeys(STAGE_NAMES, FALLBACK), took)


def _primary(
    policies: Policies, state: LiveState, deadline: Deadline, watchdog: Watchdog, where: str
) -> tuple[Decision | None, Reason | None]:
    """The primary's decision by ``deadline`` (the watchdog cancels a run past it), checked;
    with the reason it is not to be used, or ``late``."""
    token = watchdog.arm(deadline, policies.cancel)
    try:
        decision = policies.decide_primary(state, deadline)
        late = deadline.expired()
        check(state, decision)
        return decision, "late" if late else None
    except DEADLINE_ERRORS:
        return None, "deadline"
    except InfeasibleDecision as exc:
        log.warning("policy %s gave an infeasible decision in warehouse %s: %s", policies.primary_name, where, exc)
        return None, "infeasible"
    except Exception:
        if deadline.expired():  # a run stopped by the watchdog fails with the runtime's own error
            return None, "deadline"
        log.exception("policy %s failed in warehouse %s", policies.primary_name, where)
        return None, "model-error"
    finally:
        watchdog.disarm(token)
