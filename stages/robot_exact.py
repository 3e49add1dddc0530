"""Robot stage, exact: CP-SAT models whose makespan is linear in the decisions, and an assignment bound.

A robot never waits in this stage, so its finishing time is the sum of the costs (travel
to the next stop plus that stop's handling) of the stops it makes. Both models write the
makespan ``M`` as ``M >= finish_r`` with ``finish_r`` that sum, linear in Booleans, where
the first model (:func:`olsf.stages.robot_stage.solve_circuit`) tied ``M`` to time
variables through enforced inequalities that its LP could not see.

* **Capacity 1** (``exotec``): a robot carries one task at a time, so a route is a chain of
  whole tasks and the cost of a task depends only on where the robot was before it: its
  own start or the drop-off point (a station) of the task before. ``y[r,k,l]`` says robot
  ``r`` does task ``k`` coming from location ``l``. A robot's tasks, as edges from
  ``l`` to their station, must form one trail from its start: at every station the edges
  in equal the edges out, except at the one station where the route ends, and a flow from
  the start reaches every station the robot visits (so no closed walk floats apart).
  That is an exact model with ``robots x tasks x (stations + 1)`` Booleans instead of one
  circuit per robot over all pickups and drop-offs. The route is read back by Hierholzer's
  algorithm.
* **Capacity above 1** (``hai``): one circuit per robot over its start (node 0) and the
  pickup and drop-off nodes (a stop it skips carries a self-loop); ``finish_r`` is the
  arc costs summed; loads and times follow the chosen arcs as in the first model.

Both add, as redundant constraints: ``M >= sum_k x[r,k] * cheapest way into k for r``
for every robot (a bin-packing bound CP-SAT propagates without its LP); the total work
split evenly, ``m * M >= sum_r finish_r``; robots that start at one point are
interchangeable, so the earlier id finishes no earlier than the next (no permutations);
and :func:`assignment_bound`, every stop given its own predecessor (a robot's start or
another stop, each used at most once) at least cost, split over the robots, computed
before the search by the Hungarian method. Times are integers in the coarsest unit in
which every cost is exact (:func:`time_unit`), so an ``OPTIMAL`` is the optimum of the
stage's own makespan, not of a rounding of it; and they count grains, the greatest common
divisor of all costs (0.3 s on some exotec inputs, 0.02-0.033 s on hai ones): every makespan is
a whole number of grains, so every bound rounds up to the next one. That rounding is what
closes many of the last gaps, where the LP bound is within a grain of the schedule.

CP-SAT runs on one worker with a fixed seed (``cpsat.solve``). The caller passes the best
heuristic schedule: the hint, the horizon, and what stands if the search finds nothing better.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar, cast

import numpy as np
from ortools.sat.python import cp_model
from scipy.optimize import linear_sum_assignment

from olsf.simulator.domain import Point
from olsf.stages import cpsat
from olsf.stages.problems import RobotStageInput, SolveResult, evaluate_robot

Route = list[tuple[str, int]]  # ("P" | "D", task index)
Arc = tuple[int, int, cp_model.IntVar]  # (from node, to node, literal: a variable or its negation)
SolveModel = Callable[..., tuple[cp_model.CpSolver, str]]
UNITS_PER_S = (1000, 3000, 6000, 30000, 60000)  # candidate time units; the coarsest exact one is used
Key = TypeVar("Key")
NO_ARC = 1 << 40  # cost of an arc the assignment bound may not use


def time_unit(costs_s: list[float]) -> int:
    """Units per second in which every cost is an integer (to 1e-6 s); 1000 if none is."""
    for units in UNITS_PER_S:
        if all(abs(c * units - round(c * units)) < 1e-6 * units for c in costs_s):
            return units
    return UNITS_PER_S[0]


def _integer_costs(cost_s: dict[Key, float]) -> tuple[dict[Key, int], int, int]:
    """The costs as integers of one grain: ``(costs, units per second, units per grain)``.

    The grain is the greatest common divisor of the costs in :func:`time_unit`; every
    finishing time is a whole number of grains, so a bound rounds up to the next grain."""
    units = time_unit(list(cost_s.values()))
    exact = {key: round(c * units) for key, c in cost_s.items()}
    grain = math.gcd(*exact.values()) or 1
    return {key: c // grain for key, c in exact.items()}, units, grain


@dataclass(slots=True)
class _Built:
    """A model ready to solve and how to read a schedule back from its solution."""

    model: cp_model.CpModel
    makespan: cp_model.IntVar
    units: int  # per second
    grain: int  # units per grain, the model's own time step
    read: Callable[[cp_model.CpSolver], dict[str, Route]]


def solve(
    inp: RobotStageInput,
    time_limit_s: float,
    hint: SolveResult,
    simple_bound: float,
    *,
    started: float | None = None,
    workers: int = 1,
    solve_model: SolveModel | None = None,
) -> SolveResult:
    """Least makespan within ``time_limit_s`` since ``started`` (model building counts).

    ``hint`` is a feasible schedule; ``simple_bound`` a makespan bound known without search;
    ``solve_model`` runs the model (default :func:`olsf.stages.cpsat.solve`, looked up at call time)."""
    started = time.perf_counter() if started is None else started
    built = _single_model(inp, hint) if inp.capacity == 1 else _circuit_model(inp, hint)
    m, per_s = built.model, built.units / built.grain
    known = max(math.ceil(simple_bound * per_s - 1e-6), -(-assignment_bound(inp, built.units) // built.grain))
    m.add(built.makespan >= known)
    m.minimize(built.makespan)
    solver, status = (solve_model or cpsat.solve)(m, time_limit_s, started, workers=workers)
    elapsed = time.perf_counter() - started
    if status == "INFEASIBLE":  # cannot happen with a valid hint; kept so a model bug shows
        return SolveResult("robot", "exact", status, None, None, elapsed, reason="the model has no schedule")
    try:
        bound = max(solver.best_objective_bound, known) / per_s
    except RuntimeError:  # the solver never ran (the model took the budget)
        bound = known / per_s
    routes = built.read(solver) if status in ("OPTIMAL", "FEASIBLE") else {}
    result = settled(inp, status, routes, bound, hint, elapsed)
    if result.status != "OPTIMAL" and bound >= result.value - 5e-4:  # the bound alone meets the schedule
        return dataclasses.replace(result, status="OPTIMAL")  # (to evaluate_robot's rounding)
    return result


def settled(
    inp: RobotStageInput, status: str, routes: dict[str, list], bound: float, hint: SolveResult, elapsed: float
) -> SolveResult:
    """An exact model's result: its own schedule (``routes``, where ``status`` found one), or
    the hint where it found none in time or a worse one (millisecond rounding); the bound is
    the schedule's own where it is proven."""
    reason = ""
    objective = evaluate_robot(inp, routes) if status in ("OPTIMAL", "FEASIBLE") else None
    if objective is None or objective > hint.value:
        routes, objective, status = hint.solution, hint.value, "FEASIBLE"
        reason = f"CP-SAT improved on no heuristic schedule in the time limit; {hint.method}'s stands"
    if status == "OPTIMAL":
        bound = objective
    return SolveResult("robot", "exact", status, objective, round(min(bound, objective), 3), elapsed, routes, reason)


# ------------------------------------------------------------------ capacity 1


def _single_model(inp: RobotStageInput, hint: SolveResult) -> _Built:
    tasks = inp.tasks
    stations = sorted({t.dropoff for t in tasks})
    dest = [stations.index(t.dropoff) for t in tasks]
    n, s_count = len(tasks), len(stations)
    start_loc = s_count  # location index of a robot's own start
    cost_s = {
        (rid, k, loc): _whole_task_s(inp, start if loc == start_loc else stations[loc], k)
        for rid, start in inp.robots
        for k in range(n)
        for loc in range(s_count + 1)
    }
    cost, units, grain = _integer_costs(cost_s)
    horizon = math.ceil(hint.value * units / grain) + 1

    m = cp_model.CpModel()
    makespan = m.new_int_var(0, horizon, "makespan")
    y: dict[tuple[str, int, int], cp_model.IntVar] = {}
    x: dict[tuple[str, int], cp_model.IntVar] = {}
    finish: dict[str, cp_model.LinearExprT] = {}
    for rid, _ in inp.robots:
        used = m.new_bool_var(f"used{rid}")
        for k in range(n):
            x[rid, k] = m.new_bool_var(f"x{rid}_{k}")
            for loc in range(s_count + 1):
                y[rid, k, loc] = m.new_bool_var(f"y{rid}_{k}_{loc}")
            m.add(sum(y[rid, k, loc] for loc in range(s_count + 1)) == x[rid, k])
            m.add_implication(x[rid, k], used)
        m.add(sum(y[rid, k, start_loc] for k in range(n)) == used)  # one task leaves the start
        ends = [m.new_bool_var(f"end{rid}_{s}") for s in range(s_count)]
        m.add(sum(ends) == used)
        reached = [m.new_bool_var(f"reached{rid}_{s}") for s in range(s_count)]
        flow = {
            (a, s): m.new_int_var(0, s_count, f"flow{rid}_{a}_{s}")
            for a in range(s_count + 1)
            for s in range(s_count)
            if a != s
        }
        for s in range(s_count):
            into = [x[rid, k] for k in range(n) if dest[k] == s]
            m.add(sum(into) - sum(y[rid, k, s] for k in range(n)) == ends[s])  # a trail: in = out, but at its end
            for v in into:
                m.add_implication(v, reached[s])
            m.add(sum(into) >= reached[s])
            m.add(
                sum(flow[a, s] for a in range(s_count + 1) if a != s)
                - sum(flow[s, b] for b in range(s_count) if b != s)
                == reached[s]
            )
            for a in range(s_count + 1):
                if a != s:  # flow from a to s only along a task done from a that ends at s
                    m.add(flow[a, s] <= s_count * sum(y[rid, k, a] for k in range(n) if dest[k] == s))
        keys = [(k, loc) for k in range(n) for loc in range(s_count + 1)]
        finish[rid] = cp_model.LinearExpr.weighted_sum(
            [y[rid, k, loc] for k, loc in keys], [cost[rid, k, loc] for k, loc in keys]
        )
        m.add(makespan >= finish[rid])
        cheapest = [min(cost[rid, k, loc] for loc in range(s_count + 1)) for k in range(n)]
        m.add(makespan >= cp_model.LinearExpr.weighted_sum([x[rid, k] for k in range(n)], cheapest))
    for k in range(n):
        m.add_exactly_one(x[rid, k] for rid, _ in inp.robots)
    _common(m, inp, makespan, finish)
    for rid, route in hint.solution.items():
        came_from, here = {}, start_loc
        for action, k in route:
            if action == "P":
                came_from[k] = here
                here = dest[k]
        for k in range(n):
            m.add_hint(x[rid, k], k in came_from)
            for loc in range(s_count + 1):
                m.add_hint(y[rid, k, loc], came_from.get(k) == loc)

    def read(solver: cp_model.CpSolver) -> dict[str, Route]:
        return {
            rid: _trail(
                [(loc, k) for k in range(n) for loc in range(s_count + 1) if solver.value(y[rid, k, loc])],
                dest,
                start_loc,
            )
            for rid, _ in inp.robots
        }

    return _Built(m, makespan, units, grain, read)


def _whole_task_s(inp: RobotStageInput, here: Point, k: int) -> float:
    task = inp.tasks[k]
    return inp.travel_s(here, task.pickup) + task.pickup_s + inp.travel_s(task.pickup, task.dropoff) + task.dropoff_s


def _trail(edges: list[tuple[int, int]], dest: list[int], start: int) -> Route:
    """Hierholzer's trail from ``start`` over the tasks as edges (from location, task), a
    task's edge ending at its station; the lowest task first where there is a choice."""
    out: dict[int, list[int]] = {}
    for loc, k in sorted(edges, reverse=True):
        out.setdefault(loc, []).append(k)
    stack: list[tuple[int, int | None]] = [(start, None)]
    trail: list[int] = []
    while stack:
        here, via = stack[-1]
        if out.get(here):
            k = out[here].pop()
            stack.append((dest[k], k))
        else:
            stack.pop()
            if via is not None:
                trail.append(via)
    route: Route = []
    for k in reversed(trail):
        route += [("P", k), ("D", k)]
    return route


# ------------------------------------------------------------------ capacity above 1


def _point(inp: RobotStageInput, node: int, start: Point) -> Point:
    """Node 0 is the start, ``1 + 2k`` task ``k``'s pickup, ``2 + 2k`` its drop-off."""
    if node == 0:
        return start
    task = inp.tasks[(node - 1) // 2]
    return task.pickup if node % 2 == 1 else task.dropoff


def _arc_s(inp: RobotStageInput, i: int, j: int, start: Point) -> float:
    """Seconds of arc ``i -> j``: travel to ``j`` and its handling (0 back to the start: the route ends)."""
    if j == 0:
        return 0.0
    task = inp.tasks[(j - 1) // 2]
    return inp.travel_s(_point(inp, i, start), _point(inp, j, start)) + (
        task.pickup_s if j % 2 == 1 else task.dropoff_s
    )


def _arc_possible(i: int, j: int) -> bool:
    if i == j:
        return False
    if i == 0:
        return j % 2 == 1  # a route starts with a pickup
    if j == 0:
        return i % 2 == 0  # and ends with a drop-off
    return not (i % 2 == 0 and j == i - 1)  # never from a drop-off to its own pickup


def _circuit_model(inp: RobotStageInput, hint: SolveResult) -> _Built:
    n = 2 * len(inp.tasks)
    pairs = [(i, j) for i in range(n + 1) for j in range(n + 1) if _arc_possible(i, j)]
    cost_s = {(rid, i, j): _arc_s(inp, i, j, start) for rid, start in inp.robots for i, j in pairs}
    cost, units, grain = _integer_costs(cost_s)
    horizon = math.ceil(hint.value * units / grain) + 1

    m = cp_model.CpModel()
    makespan = m.new_int_var(0, horizon, "makespan")
    visit: dict[tuple[str, int], cp_model.IntVar] = {}
    arcs_of: dict[str, list[Arc]] = {}
    finish: dict[str, cp_model.LinearExprT] = {}
    for rid, _ in inp.robots:
        arcs: list[Arc] = [(0, 0, m.new_bool_var(f"idle{rid}"))]
        for i in range(1, n + 1):
            visit[rid, i] = m.new_bool_var(f"v{rid}_{i}")
            arcs.append((i, i, cast(cp_model.IntVar, visit[rid, i].negated())))  # (typed as a literal)
        useful = [(i, j) for i, j in pairs if cost[rid, i, j] <= horizon]
        lits = {(i, j): m.new_bool_var(f"a{rid}_{i}_{j}") for i, j in useful}
        arcs += [(i, j, lit) for (i, j), lit in lits.items()]
        m.add_circuit(arcs)
        arcs_of[rid] = arcs
        finish[rid] = cp_model.LinearExpr.weighted_sum(list(lits.values()), [cost[rid, i, j] for i, j in lits])
        m.add(makespan >= finish[rid])
        cheapest = dict.fromkeys(range(1, n + 1), horizon)
        for i, j in useful:
            if j:
                cheapest[j] = min(cheapest[j], cost[rid, i, j])
        m.add(makespan >= cp_model.LinearExpr.weighted_sum([visit[rid, j] for j in cheapest], list(cheapest.values())))
        for k in range(len(inp.tasks)):
            m.add(visit[rid, 1 + 2 * k] == visit[rid, 2 + 2 * k])
    for i in range(1, n + 1):
        m.add_exactly_one(visit[rid, i] for rid, _ in inp.robots)
    _common(m, inp, makespan, finish)

    # Capacity and pickup before drop-off, along the chosen arcs; a stop is on one robot
    # only, so its time and its load are one variable each.
    t = [m.new_constant(0)] + [m.new_int_var(0, horizon, f"t{i}") for i in range(1, n + 1)]
    load = [m.new_constant(0)] + [m.new_int_var(0, inp.capacity, f"l{i}") for i in range(1, n + 1)]
    for i in range(1, n + 1):
        if i % 2 == 1:
            m.add(load[i] >= 1)
        else:
            m.add(load[i] <= inp.capacity - 1)
    # Between two stops an arc costs the same on every robot: one literal for "some robot
    # takes it" carries the time and the load (a stop is entered once), not one per robot.
    taken: dict[tuple[int, int], list[cp_model.IntVar]] = {}
    for rid, arcs in arcs_of.items():
        for i, j, lit in arcs:
            if i != j and j != 0:
                if i == 0:
                    m.add(t[j] >= cost[rid, i, j]).only_enforce_if(lit)
                    m.add(load[j] == 1).only_enforce_if(lit)
                else:
                    taken.setdefault((i, j), []).append(lit)
    for (i, j), robots_arcs in taken.items():
        some = robots_arcs[0] if len(robots_arcs) == 1 else m.new_bool_var(f"some{i}_{j}")
        if len(robots_arcs) > 1:
            m.add(some == cp_model.LinearExpr.sum(robots_arcs))
        step = cost[inp.robots[0][0], i, j]
        m.add(t[j] >= t[i] + step).only_enforce_if(some)
        m.add(load[j] == load[i] + (1 if j % 2 == 1 else -1)).only_enforce_if(some)
    for k, task in enumerate(inp.tasks):
        ride = round((inp.travel_s(task.pickup, task.dropoff) + task.dropoff_s) * units) // grain
        m.add(t[2 + 2 * k] >= t[1 + 2 * k] + min(ride, horizon))

    for rid, arcs in arcs_of.items():
        seq = [1 + 2 * k if a == "P" else 2 + 2 * k for a, k in hint.solution.get(rid, [])]
        chosen = set(zip([0] + seq, seq + [0]))
        for i, j, lit in arcs:
            if i != j:
                m.add_hint(lit, (i, j) in chosen)
            elif i == 0:
                m.add_hint(lit, not seq)
        for i in range(1, n + 1):
            m.add_hint(visit[rid, i], i in seq)

    def read(solver: cp_model.CpSolver) -> dict[str, Route]:
        routes = {}
        for rid, arcs in arcs_of.items():
            nxt = {i: j for i, j, lit in arcs if i != j and solver.value(lit)}
            route: Route = []
            node = nxt.get(0)
            while node not in (None, 0):
                route.append(("P" if node % 2 == 1 else "D", (node - 1) // 2))
                node = nxt.get(node)
            routes[rid] = route
        return routes

    return _Built(m, makespan, units, grain, read)


# ------------------------------------------------------------------ shared


def _common(
    m: cp_model.CpModel, inp: RobotStageInput, makespan: cp_model.IntVar, finish: dict[str, cp_model.LinearExprT]
) -> None:
    """The total work split evenly, and no permutations of robots that start at one point."""
    m.add(len(inp.robots) * makespan >= sum(finish.values()))
    for (a, start_a), (b, start_b) in zip(inp.robots, inp.robots[1:]):
        if start_a == start_b:
            m.add(finish[a] >= finish[b])


def assignment_bound(inp: RobotStageInput, units: int) -> int:
    """The total work, in ``units``, when every stop gets its own cheapest predecessor (a
    robot's start or another stop, each used once at most), split over the robots: an
    assignment relaxation of the robots' paths, rounded up. With capacity 1 a stop is a
    whole task; otherwise pickups and drop-offs are stops, a route starting with a pickup
    and ending with a drop-off."""
    if not inp.tasks or not inp.robots:
        return 0
    c = assignment_matrix(inp, units)
    rows, cols = linear_sum_assignment(c)
    total = int(c[rows, cols].sum())
    if total >= NO_ARC:  # no assignment within the allowed arcs: no bound from here
        return 0
    return -(-total // len(inp.robots))


def assignment_matrix(inp: RobotStageInput, units: int) -> np.ndarray:
    """Rows: the robots' starts, then the stops (as predecessors); columns: the stops, then
    the robots' ends; ``NO_ARC`` where a stop may not follow."""
    m_count = len(inp.robots)
    whole = inp.capacity == 1
    n = len(inp.tasks) if whole else 2 * len(inp.tasks)
    c = np.full((m_count + n, n + m_count), NO_ARC, dtype=np.int64)
    for r, (_, start) in enumerate(inp.robots):
        c[r, n:] = 0  # an idle robot
        for j in range(n):
            if whole:
                c[r, j] = round(_whole_task_s(inp, start, j) * units)
            elif _arc_possible(0, 1 + j):
                c[r, j] = round(_arc_s(inp, 0, 1 + j, start) * units)
    for i in range(n):
        if whole or _arc_possible(1 + i, 0):
            c[m_count + i, n:] = 0  # the route may end after stop i
        for j in range(n):
            if whole and i != j:
                c[m_count + i, j] = round(_whole_task_s(inp, inp.tasks[i].dropoff, j) * units)
            elif not whole and _arc_possible(1 + i, 1 + j):
                c[m_count + i, j] = round(_arc_s(inp, 1 + i, 1 + j, inp.robots[0][1]) * units)
    return c


# ------------------------------------------------------------------ a hint for the search


def insertion_schedule(inp: RobotStageInput) -> dict[str, Route]:
    """A balanced schedule to seed the search: the longest tasks first, each put where the
    makespan grows least (every pickup and drop-off position of every robot tried, under
    the capacity), then tasks moved off the robot that finishes last while that shortens
    it. The list heuristics fill a robot before the next; this one spreads the work."""
    starts = dict(inp.robots)
    routes: dict[str, Route] = {rid: [] for rid, _ in inp.robots}
    span = {rid: 0.0 for rid, _ in inp.robots}
    order = sorted(range(len(inp.tasks)), key=lambda k: (-_whole_task_s(inp, inp.tasks[k].pickup, k), k))
    for k in order:
        best = None
        for rid, _ in inp.robots:
            placed = _cheapest_insertion(inp, starts[rid], routes[rid], k)
            if placed is None:
                continue
            seconds, route = placed
            key = (max([seconds] + [span[r] for r in span if r != rid]), seconds, rid)
            if best is None or key < best[0]:
                best = (key, rid, route, seconds)
        assert best is not None  # every robot can take any task: some insertion exists
        _, rid, route, seconds = best
        routes[rid], span[rid] = route, seconds
    for _ in range(4 * len(inp.tasks)):  # move tasks off the last robot while it helps
        last = max(span, key=lambda r: (span[r], r))
        moved = False
        for k in sorted({k for _, k in routes[last]}):
            rest = [stop for stop in routes[last] if stop[1] != k]
            rest_s = _route_s(inp, starts[last], rest)
            for rid, _ in inp.robots:
                if rid == last:
                    continue
                placed = _cheapest_insertion(inp, starts[rid], routes[rid], k)
                if placed is not None and max(placed[0], rest_s) < span[last] - 1e-9:
                    routes[rid], span[rid] = placed[1], placed[0]
                    routes[last], span[last] = rest, rest_s
                    moved = True
                    break
            if moved:
                break
        if not moved:
            break
    return routes


def _route_s(inp: RobotStageInput, start: Point, route: Route) -> float:
    here, t = start, 0.0
    for action, k in route:
        task = inp.tasks[k]
        point, handling = (task.pickup, task.pickup_s) if action == "P" else (task.dropoff, task.dropoff_s)
        t += inp.travel_s(here, point) + handling
        here = point
    return t


def _cheapest_insertion(inp: RobotStageInput, start: Point, route: Route, k: int) -> tuple[float, Route] | None:
    """The shortest route with task ``k``'s pickup and drop-off inserted, within capacity."""
    best: tuple[float, Route] | None = None
    loads = [0]
    for action, _ in route:
        loads.append(loads[-1] + (1 if action == "P" else -1))
    for i in range(len(route) + 1):
        if loads[i] + 1 > inp.capacity:
            continue
        for j in range(i, len(route) + 1):
            if j > i and loads[j] + 1 > inp.capacity:
                break  # the tote would be on board past a point already full
            candidate = route[:i] + [("P", k)] + route[i:j] + [("D", k)] + route[j:]
            seconds = _route_s(inp, start, candidate)
            if best is None or seconds < best[0] - 1e-9:
                best = (seconds, candidate)
    return best
