"""Robot stage: assign and sequence tote tasks under the capacity limit, least makespan.

``exact`` (:func:`solve_exact`) is :mod:`olsf.stages.robot_exact`: CP-SAT models in which
a robot's finishing time is linear in the decisions (a flow of whole tasks over the
stations with capacity 1, one circuit per robot above), with an assignment bound.
:func:`solve_circuit` is the first model, kept for ``cpsat-rh``, whose recorded traces it
made, and for the stage table's comparison: one circuit per robot over its start and the
task nodes (a node a robot skips carries a self-loop), times and loads propagated along
the chosen arcs, every drop-off after its pickup, never more than ``capacity`` on board
(docs/stages.md). The best heuristic schedule seeds both as a hint, so a time-limited run
is never worse than the heuristics; the status says whether the optimum was proven.

Heuristics, list scheduling in the spirit of each policy: the robot free earliest takes a
batch of up to ``capacity`` tasks, carried out in nearest-next order: ``r3`` the nearest
pickups from where it stands; ``g3`` the batch for one drop-off point (a station) whose
first pickup is nearest; ``csgh`` the first batch of every robot chosen by a Hungarian
matching of robots to tasks (travel to the pickup plus the task's own time), then
filled with the tasks adding the least detour, up to an even share of the tasks.
"""

from __future__ import annotations

import time

import numpy as np
from ortools.sat.python import cp_model
from scipy.optimize import linear_sum_assignment

from olsf.stages import cpsat, robot_exact
from olsf.stages.problems import RobotStageInput, SolveResult, evaluate_robot

Route = list[tuple[str, int]]  # ("P" | "D", task index)
MS = 1000  # CP-SAT works in integer milliseconds


# ------------------------------------------------------------------ heuristics


def _sequence(inp: RobotStageInput, start, batch: list[int]) -> tuple[Route, float, tuple]:
    """Nearest-next stops over ``batch`` from ``start``; returns (stops, seconds, end point)."""
    pending, stops = list(batch), []
    onboard: list[int] = []
    pos, t = start, 0.0
    while pending or onboard:
        options = [(inp.travel_s(pos, inp.tasks[k].dropoff), 0, k) for k in onboard]
        if len(onboard) < inp.capacity:
            options += [(inp.travel_s(pos, inp.tasks[k].pickup), 1, k) for k in pending]
        travel, is_pickup, k = min(options)
        task = inp.tasks[k]
        if is_pickup:
            pending.remove(k)
            onboard.append(k)
            stops.append(("P", k))
            t += travel + task.pickup_s
            pos = task.pickup
        else:
            onboard.remove(k)
            stops.append(("D", k))
            t += travel + task.dropoff_s
            pos = task.dropoff
    return stops, t, pos


def _task_s(inp: RobotStageInput, k: int) -> float:
    task = inp.tasks[k]
    return task.pickup_s + inp.travel_s(task.pickup, task.dropoff) + task.dropoff_s


def _list_schedule(inp: RobotStageInput, method: str, choose, first_batches=None) -> SolveResult:
    started = time.perf_counter()
    if not inp.robots:
        return SolveResult("robot", method, "INFEASIBLE", None, None, 0.0, reason="no robots")
    free = {rid: (0.0, pos) for rid, pos in inp.robots}
    routes: dict[str, Route] = {rid: [] for rid, _ in inp.robots}
    left = list(range(len(inp.tasks)))
    for rid, batch in (first_batches or {}).items():
        stops, dt, end = _sequence(inp, free[rid][1], batch)
        routes[rid] += stops
        free[rid] = (dt, end)
        left = [k for k in left if k not in batch]
    while left:
        rid = min(free, key=lambda r: (free[r][0], r))
        t, pos = free[rid]
        batch = choose(inp, pos, left)
        stops, dt, end = _sequence(inp, pos, batch)
        routes[rid] += stops
        free[rid] = (t + dt, end)
        left = [k for k in left if k not in batch]
    makespan = evaluate_robot(inp, routes)
    return SolveResult("robot", method, "HEURISTIC", makespan, None, time.perf_counter() - started, routes)


def _nearest_chain(inp: RobotStageInput, pos, left: list[int]) -> list[int]:
    batch: list[int] = []
    here = pos
    while left and len(batch) < inp.capacity:
        k = min(
            (k for k in left if k not in batch),
            key=lambda k: (inp.travel_s(here, inp.tasks[k].pickup), k),
            default=None,
        )
        if k is None:
            break
        batch.append(k)
        here = inp.tasks[k].pickup
    return batch


def solve_r3(inp: RobotStageInput) -> SolveResult:
    return _list_schedule(inp, "r3", _nearest_chain)


def _same_destination(inp: RobotStageInput, pos, left: list[int]) -> list[int]:
    groups: dict[tuple, list[int]] = {}
    for k in left:
        groups.setdefault(inp.tasks[k].dropoff, []).append(k)
    best = min(groups.values(), key=lambda ks: (min(inp.travel_s(pos, inp.tasks[k].pickup) for k in ks), ks[0]))
    return _nearest_chain(inp, pos, best)


def solve_g3(inp: RobotStageInput) -> SolveResult:
    return _list_schedule(inp, "g3", _same_destination)


def _least_detour(inp: RobotStageInput, lead: int, left: list[int]) -> list[int]:
    """The lead task and the tasks adding the least detour, up to an even share of the work
    (filling one robot to capacity while others stand idle lengthens the makespan)."""
    batch = [lead]
    points = [inp.tasks[lead].pickup, inp.tasks[lead].dropoff]
    share = -(-len(inp.tasks) // len(inp.robots))
    while len(batch) < min(inp.capacity, share):
        rest = [k for k in left if k not in batch]
        if not rest:
            break

        def detour(k: int, points=points) -> tuple:
            t = inp.tasks[k]
            return (min(inp.travel_s(t.pickup, q) for q in points) + min(inp.travel_s(t.dropoff, q) for q in points), k)

        k = min(rest, key=detour)
        batch.append(k)
        points += [inp.tasks[k].pickup, inp.tasks[k].dropoff]
    return batch


def solve_csgh(inp: RobotStageInput) -> SolveResult:
    if not inp.robots or not inp.tasks:
        return _list_schedule(inp, "csgh", _nearest_chain)
    pos = np.array([p for _, p in inp.robots])
    pickups = np.array([t.pickup for t in inp.tasks])
    cost = np.abs(pos[:, None, :] - pickups[None, :, :]).sum(axis=2) / inp.v_floor_mps
    cost += np.array([_task_s(inp, k) for k in range(len(inp.tasks))])[None, :]
    rows, cols = linear_sum_assignment(cost)
    first, taken = {}, set()
    for r, k in sorted(zip(rows.tolist(), cols.tolist()), key=lambda rk: cost[rk[0], rk[1]]):
        left = [j for j in range(len(inp.tasks)) if j not in taken]
        batch = _least_detour(inp, k, [j for j in left if j != k] + [k]) if k not in taken else []
        if batch:
            first[inp.robots[r][0]] = batch
            taken.update(batch)

    def choose(inp_, here, left):
        lead = min(left, key=lambda k: (inp.travel_s(here, inp.tasks[k].pickup) + _task_s(inp, k), k))
        return _least_detour(inp, lead, left)

    return _list_schedule(inp, "csgh", choose, first)


METHODS = {"r3": solve_r3, "g3": solve_g3, "csgh": solve_csgh}


# ------------------------------------------------------------------ exact


def solve_exact(inp: RobotStageInput, time_limit_s: float = 10.0, *, workers: int = 1) -> SolveResult:
    """The stage's exact method: :func:`olsf.stages.robot_exact.solve`, hinted with the best of
    the heuristics and :func:`olsf.stages.robot_exact.insertion_schedule`."""
    started = time.perf_counter()
    if not inp.robots:
        return SolveResult("robot", "exact", "INFEASIBLE", None, None, 0.0, reason="no robots to carry the tasks")
    if not inp.tasks:
        return SolveResult("robot", "exact", "OPTIMAL", 0.0, 0.0, 0.0, {rid: [] for rid, _ in inp.robots})
    routes = robot_exact.insertion_schedule(inp)
    spread = SolveResult("robot", "insertion", "HEURISTIC", evaluate_robot(inp, routes), None, 0.0, routes)
    hint = min([method(inp) for method in METHODS.values()] + [spread], key=lambda r: r.value)
    return robot_exact.solve(inp, time_limit_s, hint, lower_bound(inp), started=started, workers=workers)


def solve_circuit(inp: RobotStageInput, time_limit_s: float = 10.0, *, workers: int = 1) -> SolveResult:
    """The first exact model (one circuit per robot, times tied to the makespan by enforced
    inequalities): ``cpsat-rh`` plans with it, and the stage table compares against it."""
    started = time.perf_counter()
    if not inp.robots:
        return SolveResult("robot", "exact", "INFEASIBLE", None, None, 0.0, reason="no robots to carry the tasks")
    if not inp.tasks:
        return SolveResult("robot", "exact", "OPTIMAL", 0.0, 0.0, 0.0, {rid: [] for rid, _ in inp.robots})
    hint = min((method(inp) for method in METHODS.values()), key=lambda r: r.value)  # the best heuristic schedule
    n = 2 * len(inp.tasks)  # node 1 + 2k: pickup of task k, node 2 + 2k: its drop-off; node 0: the robot's start

    def point(node: int, start):
        if node == 0:
            return start
        task = inp.tasks[(node - 1) // 2]
        return task.pickup if node % 2 == 1 else task.dropoff

    def handle(node: int) -> float:
        task = inp.tasks[(node - 1) // 2]
        return task.pickup_s if node % 2 == 1 else task.dropoff_s

    horizon = int(np.ceil(hint.value * MS)) + n + 1  # + 1 ms of rounding per arc
    m = cp_model.CpModel()
    t = [m.new_constant(0)] + [m.new_int_var(0, horizon, f"t{i}") for i in range(1, n + 1)]
    makespan = m.new_int_var(0, horizon, "makespan")
    visit = {}
    arcs_of = {}
    for rid, start in inp.robots:
        load = [m.new_constant(0)] + [m.new_int_var(0, inp.capacity, f"l{rid}_{i}") for i in range(1, n + 1)]
        arcs: list[tuple[int, int, cp_model.BoolVarT]] = [(0, 0, m.new_bool_var(f"idle{rid}"))]
        for i in range(1, n + 1):
            visit[rid, i] = m.new_bool_var(f"v{rid}_{i}")
            arcs.append((i, i, visit[rid, i].negated()))
        for i in range(n + 1):
            for j in range(1, n + 1):
                if i == j or not _arc_possible(i, j, inp.capacity):
                    continue
                lit = m.new_bool_var(f"a{rid}_{i}_{j}")
                arcs.append((i, j, lit))
                step = round((inp.travel_s(point(i, start), point(j, start)) + handle(j)) * MS)
                m.add(t[j] >= t[i] + step).only_enforce_if(lit)
                m.add(load[j] == load[i] + (1 if j % 2 == 1 else -1)).only_enforce_if(lit)
            if i > 0 and i % 2 == 0:  # a drop-off may end the route
                arcs.append((i, 0, m.new_bool_var(f"e{rid}_{i}")))
        m.add_circuit(arcs)
        arcs_of[rid] = arcs
        for k in range(len(inp.tasks)):
            m.add(visit[rid, 1 + 2 * k] == visit[rid, 2 + 2 * k])
    for i in range(1, n + 1):
        m.add_exactly_one(visit[rid, i] for rid, _ in inp.robots)
    for k, task in enumerate(inp.tasks):
        m.add(t[2 + 2 * k] >= t[1 + 2 * k] + round((inp.travel_s(task.pickup, task.dropoff) + task.dropoff_s) * MS))
        m.add(makespan >= t[2 + 2 * k])
    simple_bound = lower_bound(inp)
    m.add(makespan >= int(simple_bound * MS))
    m.minimize(makespan)
    _add_hint(m, hint.solution, arcs_of, visit, n)
    solver, status = cpsat.solve(m, time_limit_s, started, workers=workers)
    elapsed = time.perf_counter() - started
    if status == "INFEASIBLE":  # cannot happen with a valid hint; kept so a model bug shows
        return SolveResult("robot", "exact", status, None, None, elapsed, reason="the model has no schedule")
    try:
        bound = max(solver.best_objective_bound / MS, simple_bound)
    except RuntimeError:  # the solver never ran (the model took the budget)
        bound = simple_bound
    found = status in ("OPTIMAL", "FEASIBLE")
    routes = {rid: _route_from(solver, arcs_of[rid], n) for rid, _ in inp.robots} if found else {}
    return robot_exact.settled(inp, status, routes, bound, hint, elapsed)


def lower_bound(inp: RobotStageInput) -> float:
    """Makespan bounds that need no search: the longest single task from its nearest robot,
    and the total handling (never shared between robots) split evenly."""
    if not inp.tasks:
        return 0.0
    longest = max(
        min(inp.travel_s(start, task.pickup) for _, start in inp.robots) + _task_s(inp, k)
        for k, task in enumerate(inp.tasks)
    )
    handling = sum(task.pickup_s + task.dropoff_s for task in inp.tasks) / len(inp.robots)
    return max(longest, handling)


def _arc_possible(i: int, j: int, capacity: int) -> bool:
    if i == 0:
        return j % 2 == 1  # a route starts with a pickup
    if capacity == 1:  # with one tote on board, a pickup is followed by its own drop-off
        if i % 2 == 1:
            return j == i + 1
        return j % 2 == 1
    return not (i % 2 == 0 and j == i - 1)  # never from a drop-off to its own pickup


def _route_from(solver, arcs, n: int) -> Route:
    nxt = {i: j for i, j, lit in arcs if i != j and solver.value(lit)}
    route, node = [], nxt.get(0)
    while node not in (None, 0):
        route.append(("P" if node % 2 == 1 else "D", (node - 1) // 2))
        node = nxt.get(node)
    return route


def _add_hint(m: cp_model.CpModel, routes, arcs_of, visit, n: int) -> None:
    for rid, arcs in arcs_of.items():
        nodes = [1 + 2 * k if a == "P" else 2 + 2 * k for a, k in routes.get(rid, [])]
        used = set(zip([0] + nodes, nodes + [0]))
        for i, j, lit in arcs:
            if i != j:
                m.add_hint(lit, (i, j) in used)
        for i in range(1, n + 1):
            m.add_hint(visit[rid, i], i in nodes)
