"""Each learned stage's decision on a live draft, as a sequence of subproblem rows.

These generators are the action spaces the learned heads and the RL env share: each
yields a subproblem (whose ``observe(k)`` is what a head sees), receives the key of the
chosen row, applies it to the subproblem and the draft, and yields the next, until the
stage is done. The ``bq`` choosers answer with a head, the env with an agent's action, so
both make exactly the same decisions for the same choices.

* :func:`order_steps`: stations with free slots by id; for each, pool orders one at a
  time until its slots are full, the pool is empty or the answer is no action (row 0);
* :func:`tote_steps`: one row for one uncovered (station, SKU) demand: a stored tote or
  none; the generator returns the chosen tote id (or None);
* :func:`robot_steps`: the idle robots' next trips over the task list, stop by stop, the
  robot with the earliest clock first, up to ``capacity`` pickups each; at the end every
  new move a route picks up is committed (``draft.move``) and the routes planned.
"""

from __future__ import annotations

from collections.abc import Generator

from olsf.features.observation import NO_ACTION
from olsf.features.online import LiveMove, order_subproblem, robot_subproblem, tote_subproblem
from olsf.features.order import OrderSubproblem
from olsf.features.robot import RobotSubproblem
from olsf.features.tote import ToteSubproblem
from olsf.simulator.domain import Stop
from olsf.simulator.draft import DecisionDraft
from olsf.simulator.state import OrderState, StationState


def order_steps(draft: DecisionDraft, pool: list[OrderState]) -> Generator[OrderSubproblem, object, None]:
    """Open orders of ``pool`` (removing them from it) at the stations with free slots."""
    free = [s for s in sorted(draft.state.stations.values(), key=lambda s: s.id) if draft.free_slots(s) > 0]
    for k, station in enumerate(free):
        if not pool:
            break
        by_id = {o.id: o for o in pool}
        sub = order_subproblem(draft, station, pool, [draft.free_slots(s) for s in free[k + 1 :]])
        while sub.slots_left > 0 and not sub.done:
            key = yield sub
            if key == NO_ACTION:
                break
            sub.apply(key)
            draft.open(key, station.id)
            pool.remove(by_id[key])


def tote_steps(
    draft: DecisionDraft, station: StationState, sku: str, gap: int, candidates: list[str], later_units: int
) -> Generator[ToteSubproblem, object, str | None]:
    """The stored tote (of ``candidates``) to send to ``station`` for ``sku``, or None."""
    key = yield tote_subproblem(draft, station, sku, gap, candidates, later_units)
    return None if key == NO_ACTION else key


def robot_steps(
    draft: DecisionDraft, robots: list[str], tasks: list[LiveMove]
) -> Generator[RobotSubproblem, object, None]:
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


def drive(steps: Generator, answer) -> object:
    """Run ``steps`` to its end, answering each subproblem with ``answer(sub)``; its return value."""
    try:
        sub = next(steps)
        while True:
            sub = steps.send(answer(sub))
    except StopIteration as stop:
        return stop.value
