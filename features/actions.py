"""Each learned stage's decision on a live draft, as a sequence of subproblem rows.

These generators are the action spaces the learned heads and the RL env share: each
yields a subproblem (whose ``observe(k)`` is what a head sees), receives the key of the
chosen row, applies it to the subproblem and the draft, and yields the next, until the
stage is done. The ``bq`` choosers answer with a head, the env with an agent's action, so
both make exactly the same decisions for the same choices.

* :func:`order_steps`: (pool order, station with free slots) pairs, one at a time until
  the slots are full, the pool is empty or the answer is no action (row 0);
* :func:`tote_steps`: one row for one uncovered (station, SKU) demand: a stored tote, a
  transfer from another station, or none; the generator returns the chosen tote id (or None);
* :func:`hold_steps`: one row for one leaving tote: hold it at its station or return it;
* :func:`robot_steps`: the idle robots' next trips over the task list, stop by stop, the
  robot with the earliest clock first, up to ``capacity`` pickups each; at the end every
  new move a route picks up is committed (``draft.move``) and the routes planned.
"""

from __future__ import annotations

from collections.abc import Callable, Generator
from typing import Any, TypeVar

from olsf.features.hold import HOLD, HoldSubproblem
from olsf.features.observation import NO_ACTION
from olsf.features.online import LiveMove, hold_subproblem, order_subproblem, robot_subproblem, tote_subproblem
from olsf.features.order import OrderSubproblem
from olsf.features.robot import RobotSubproblem
from olsf.features.tote import ToteSubproblem
from olsf.simulator.domain import Stop
from olsf.simulator.draft import DecisionDraft
from olsf.simulator.state import OrderState, StationState, ToteState


def order_steps(
    draft: DecisionDraft, pool: list[OrderState]
) -> Generator[OrderSubproblem, tuple[str, str] | str, None]:
    """Open orders of ``pool`` (removing them from it) at the stations with free slots."""
    if not pool:
        return
    by_id = {o.id: o for o in pool}
    sub = order_subproblem(draft, pool)
    while sub.slots_left > 0 and not sub.done:
        key = yield sub
        if key == NO_ACTION:
            break
        sub.apply(key)
        assert not isinstance(key, str)  # sub.apply took it: an (order, station) pair
        oid, station = key
        draft.open(oid, station)
        pool.remove(by_id[oid])


def tote_steps(
    draft: DecisionDraft,
    station: StationState,
    sku: str,
    gap: int,
    stored: list[str],
    transfers: list[ToteState],
    later_units: int,
) -> Generator[ToteSubproblem, str, str | None]:
    """The tote (a ``stored`` id or one of ``transfers``) to send to ``station`` for ``sku``, or None."""
    key = yield tote_subproblem(draft, station, sku, gap, stored, transfers, later_units)
    return None if key == NO_ACTION else key


def hold_steps(
    draft: DecisionDraft, station: StationState, tote: ToteState, **demand
) -> Generator[HoldSubproblem, str, bool]:
    """True where ``tote`` stays at ``station`` (``demand``: :func:`hold_subproblem`'s keywords)."""
    return (yield hold_subproblem(draft, station, tote, **demand)) == HOLD


def robot_steps(
    draft: DecisionDraft, robots: list[str], tasks: list[LiveMove]
) -> Generator[RobotSubproblem, tuple[str, int] | str, None]:
    """Routes for the idle ``robots`` over ``tasks``, then committed to the draft."""
    sub = robot_subproblem(draft, robots, tasks)
    while not sub.done:
        sub.apply((yield sub))
    for rid, route in sub.routes.items():
        if not route:
            continue
        for action, i in route:
            if action == "P" and not tasks[i].existing:
                draft.move(tasks[i].tote.id, tasks[i].dest)
        stops = [
            Stop("load", tasks[i].tote.id, tasks[i].origin_place)
            if a == "P"
            else Stop("unload", tasks[i].tote.id, tasks[i].dest_place)
            for a, i in route
        ]
        draft.plan(rid, stops)


S = TypeVar("S")
R = TypeVar("R")


def drive(steps: Generator[S, Any, R], answer: Callable[[S], object]) -> R:
    """Run ``steps`` to its end, answering each subproblem with ``answer(sub)``; its return value."""
    try:
        sub = next(steps)
        while True:
            sub = steps.send(answer(sub))
    except StopIteration as stop:
        return stop.value
