"""The robot stage's exact models (stages/robot_exact.py) against a brute force and the first model.

Tiny inputs are solved three ways: every schedule enumerated, the new models, and the
first circuit model run to proof; all must give one optimum. On S inputs the new model's
schedules must pass the stage's own checker, its bound must stay below them, and where it
proves an optimum that optimum must be no worse than the first model's incumbent.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.optimize import linprog

from olsf.simulator.instances import generate
from olsf.stages import robot_exact, robot_stage
from olsf.stages.problems import RobotStageInput, RobotTask, StageInputError, evaluate_robot
from olsf.stages.solve import stage_input

Route = list[tuple[str, int]]


def tiny_input(seed: int, tasks: int, robots: int, capacity: int) -> RobotStageInput:
    """Pickups on a small storage grid, drop-offs at two stations, handling in half seconds."""
    rng = np.random.default_rng(seed)
    stations = [(1.5, -3.0), (4.5, -3.0)]
    made = tuple(
        RobotTask(
            f"T{k}",
            (1.2 * int(rng.integers(0, 5)), 1.2 * int(rng.integers(0, 3))),
            0.5 * int(rng.integers(6, 25)),
            stations[int(rng.integers(0, 2))],
            5.0,
        )
        for k in range(tasks)
    )
    starts = tuple((f"R{r}", (1.2 * int(rng.integers(0, 5)), 0.0)) for r in range(robots))
    return RobotStageInput(made, starts, capacity, 1.5)


def robot_routes(tasks: tuple[int, ...], capacity: int) -> list[Route]:
    """Every stop order of ``tasks`` for one robot: each pickup before its drop-off, never
    more than ``capacity`` on board."""
    stops = [("P", k) for k in tasks] + [("D", k) for k in tasks]
    found = []
    for order in itertools.permutations(stops):
        onboard: set[int] = set()
        ok = True
        for action, k in order:
            if action == "P":
                onboard.add(k)
                ok = len(onboard) <= capacity
            else:
                ok = k in onboard
                onboard.discard(k)
            if not ok:
                break
        if ok:
            found.append(list(order))
    return found


def route_s(inp: RobotStageInput, start: tuple[float, float], route: Route) -> float:
    """Seconds one robot takes over ``route``, written out apart from the stage's evaluator."""
    here, t = start, 0.0
    for action, k in route:
        task = inp.tasks[k]
        point, handling = (task.pickup, task.pickup_s) if action == "P" else (task.dropoff, task.dropoff_s)
        t += (abs(here[0] - point[0]) + abs(here[1] - point[1])) / inp.v_floor_mps + handling
        here = point
    return t


def brute_force(inp: RobotStageInput) -> float:
    """The least makespan over every assignment of tasks to robots and every stop order."""
    best = float("inf")
    for owner in itertools.product(range(len(inp.robots)), repeat=len(inp.tasks)):
        span = 0.0
        for r, (_, start) in enumerate(inp.robots):
            ks = tuple(k for k, o in enumerate(owner) if o == r)
            span = max(span, min(route_s(inp, start, rt) for rt in robot_routes(ks, inp.capacity)))
        best = min(best, span)
    return round(best, 3)


@pytest.mark.parametrize("capacity", [1, 2])
@pytest.mark.parametrize("seed", range(4))
def test_tiny_inputs_have_the_brute_force_optimum(seed, capacity):
    inp = tiny_input(seed, tasks=3 if capacity > 1 else 4, robots=2, capacity=capacity)
    optimum = brute_force(inp)
    new = robot_stage.solve_exact(inp, time_limit_s=120)  # stops at the proven optimum, long before
    old = robot_stage.solve_circuit(inp, time_limit_s=120)
    assert new.status == old.status == "OPTIMAL"
    assert new.objective == pytest.approx(optimum, abs=1e-3) == old.objective
    assert evaluate_robot(inp, new.solution) == new.objective
    assert robot_exact.assignment_bound(inp, 1000) / 1000 <= optimum + 1e-9


@pytest.mark.parametrize("system, name, seed", [("hai", "S-2", 1), ("hai", "S-2", 0), ("exotec", "S-2", 2)])
def test_the_new_model_agrees_with_the_first_one_run_to_proof(system, name, seed):
    inp = stage_input(generate(name, system, seed), "robot")
    old = robot_stage.solve_circuit(inp, time_limit_s=120)
    new = robot_stage.solve_exact(inp, time_limit_s=120)
    assert old.status == new.status == "OPTIMAL"
    assert new.objective == pytest.approx(old.objective, abs=1e-3)


@pytest.mark.parametrize("system", ["hai", "exotec"])
def test_schedules_are_feasible_bounded_and_no_worse_than_the_first_model(system):
    for name, seed in (("S-1", 3), ("S-3", 4), ("S-6", 1)):
        inp = stage_input(generate(name, system, seed), "robot")
        new = robot_stage.solve_exact(inp, time_limit_s=2)
        assert new.status in ("OPTIMAL", "FEASIBLE")
        assert evaluate_robot(inp, new.solution) == new.objective
        assert robot_stage.lower_bound(inp) - 1e-6 <= new.bound <= new.objective
        best_heuristic = min(method(inp).objective for method in robot_stage.METHODS.values())
        assert new.objective <= best_heuristic
        if new.status == "OPTIMAL":
            assert new.objective <= robot_stage.solve_circuit(inp, time_limit_s=2).objective + 1e-6


def test_the_assignment_bound_is_the_assignment_lp_solved_by_highs():
    """The Hungarian value equals the LP of the same assignment solved by HiGHS (an
    assignment polytope is integral), for both stop encodings."""
    for capacity in (1, 3):
        inp = tiny_input(7, tasks=5, robots=2, capacity=capacity)
        bound = robot_exact.assignment_bound(inp, 1000)
        cost = robot_exact.assignment_matrix(inp, 1000)
        rows, cols = cost.shape
        allowed = cost < robot_exact.NO_ARC
        c = np.where(allowed, cost, 0).astype(float).ravel()
        a_eq = np.zeros((rows + cols, rows * cols))
        for i in range(rows):
            a_eq[i, i * cols : (i + 1) * cols] = 1
        for j in range(cols):
            a_eq[rows + j, j::cols] = 1
        bounds = [(0, 1 if ok else 0) for ok in allowed.ravel()]
        lp = linprog(c, A_eq=a_eq, b_eq=np.ones(rows + cols), bounds=bounds, method="highs")
        assert lp.status == 0
        assert bound == -(-round(lp.fun) // len(inp.robots))


def test_an_input_gets_the_same_schedule_every_time():
    inp = stage_input(generate("S-2", "exotec", 0), "robot")
    first, second = (robot_stage.solve_exact(inp, time_limit_s=60) for _ in range(2))
    assert first.status == "OPTIMAL" and first.solution == second.solution


def test_the_time_unit_makes_every_cost_exact():
    assert robot_exact.time_unit([1.25, 3.0]) == 1000
    assert robot_exact.time_unit([1 / 15, 0.5]) == 3000  # 0.1 m at 1.5 m/s
    assert robot_exact.time_unit([1 / 7]) == 1000  # none exact: milliseconds, rounded


def test_a_trail_of_whole_tasks_is_read_back_as_a_feasible_route():
    tasks = (
        RobotTask("T0", (0.0, 0.0), 1.0, (0.0, -3.0), 1.0),
        RobotTask("T1", (1.2, 0.0), 1.0, (2.4, -3.0), 1.0),
        RobotTask("T2", (2.4, 1.2), 1.0, (0.0, -3.0), 1.0),
    )
    # from the start (location 2) task 0 to station 0, task 1 from station 0 to station 1,
    # task 2 from station 1 back to station 0
    route = robot_exact._trail([(2, 0), (0, 1), (1, 2)], dest=[0, 1, 0], start=2)
    assert route == [("P", 0), ("D", 0), ("P", 1), ("D", 1), ("P", 2), ("D", 2)]
    inp = RobotStageInput(tasks, (("R0", (0.0, 0.0)),), 1, 1.0)
    assert evaluate_robot(inp, {"R0": route}) > 0
    with pytest.raises(StageInputError):
        evaluate_robot(inp, {"R0": route[:2]})
