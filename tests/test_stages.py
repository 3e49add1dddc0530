"""The stage subproblems: exact CP-SAT against an independent HiGHS model, heuristics'
validity, time limits and infeasible inputs."""

import json
import subprocess
import sys
import time

import numpy as np
import pytest
from scipy.optimize import LinearConstraint, milp

from olsf.simulator.instances import generate
from olsf.stages import cpsat, order_stage, robot_stage, tote_stage
from olsf.stages.problems import (
    OrderStageInput,
    RobotStageInput,
    RobotTask,
    StageInputError,
    StageTote,
    ToteStageInput,
    check_order,
    check_tote,
    evaluate_robot,
)
from olsf.stages.solve import stage_input


def highs_order_optimum(inp: OrderStageInput) -> int:
    """A second formulation, on HiGHS: an aggregated SKU-in-bin constraint per (SKU, bin),
    no symmetry breaking, written without the CP-SAT model's code."""
    orders, bins = inp.orders, inp.bins
    skus = sorted(set().union(*(need for _, need in orders)))
    nx, ny = len(orders) * len(bins), len(skus) * len(bins)
    xi = lambda i, j: i * len(bins) + j
    yi = lambda k, j: nx + k * len(bins) + j
    rows, lo, hi = [], [], []
    for i in range(len(orders)):  # each order in one bin
        r = np.zeros(nx + ny)
        r[[xi(i, j) for j in range(len(bins))]] = 1
        rows.append(r), lo.append(1), hi.append(1)
    for j, (station, _) in enumerate(bins):  # slots
        r = np.zeros(nx + ny)
        r[[xi(i, j) for i in range(len(orders))]] = 1
        rows.append(r), lo.append(0), hi.append(inp.slots(station))
    for k, sku in enumerate(skus):  # sum of orders needing the SKU in a bin <= n * y
        users = [i for i, (_, need) in enumerate(orders) if sku in need]
        for j in range(len(bins)):
            r = np.zeros(nx + ny)
            r[[xi(i, j) for i in users]] = 1
            r[yi(k, j)] = -len(users)
            rows.append(r), lo.append(-np.inf), hi.append(0)
    c = np.r_[np.zeros(nx), 2 * np.ones(ny)]
    res = milp(c, constraints=LinearConstraint(np.array(rows), lo, hi), integrality=np.ones(nx + ny), bounds=(0, 1))
    assert res.success, res.message
    return round(res.fun)


CROSS = [("S-1", s, seed) for s in ("hai", "exotec") for seed in range(4)] + [("S-2", "hai", 0), ("S-3", "exotec", 1)]


@pytest.mark.parametrize("name, system, seed", CROSS)
def test_order_stage_optimum_agrees_with_highs(name, system, seed):
    inp = stage_input(generate(name, system, seed), "order")
    exact = order_stage.solve_exact(inp, time_limit_s=600)  # stops at the proven optimum, long before
    assert exact.status == "OPTIMAL"
    check_order(inp, exact.solution)
    assert exact.objective == highs_order_optimum(inp)


@pytest.mark.parametrize("system", ["hai", "exotec"])
@pytest.mark.parametrize("stage", ["order", "tote", "robot"])
def test_heuristics_are_valid_and_never_beat_a_proven_bound(stage, system):
    inp = stage_input(generate("S-2", system, 5), stage)
    module = {"order": order_stage, "tote": tote_stage, "robot": robot_stage}[stage]
    exact = module.solve_exact(inp, time_limit_s=5)
    assert exact.status in ("OPTIMAL", "FEASIBLE") and exact.bound <= exact.objective
    for method, solve in module.METHODS.items():
        r = solve(inp)
        assert r.status == "HEURISTIC" and r.objective >= exact.bound - 1e-6, method
        if stage == "order":
            check_order(inp, r.solution)
        elif stage == "tote":
            check_tote(inp, r.solution["uses"])
        else:
            assert evaluate_robot(inp, r.solution) == r.objective
        if exact.status == "OPTIMAL":
            assert r.objective >= exact.objective - 1e-6


BUDGETS: list[float] = []  # what RecordingSolver was told, solve by solve


class RecordingSolver(cpsat.cp_model.CpSolver):
    """CP-SAT, remembering the time limit it was told at each solve."""

    def Solve(self, model, *args, **kwargs):
        BUDGETS.append(self.parameters.max_time_in_seconds)
        return super().Solve(model, *args, **kwargs)


def test_the_cpsat_wrapper_stops_within_what_is_left(monkeypatch):
    """Told a budget, CP-SAT gets 90% of what model building left of it (no clock is read
    against a limit here; how close the wall time stays to it is bench/stage_table.py's)."""
    monkeypatch.setattr(cpsat.cp_model, "CpSolver", RecordingSolver)
    BUDGETS.clear()
    m = cpsat.cp_model.CpModel()
    x = m.NewIntVar(0, 10, "x")
    m.Maximize(x)
    solver, status = cpsat.solve(m, 100.0, time.perf_counter())
    assert status == "OPTIMAL" and solver.Value(x) == 10
    [budget] = BUDGETS
    assert 80.0 < budget <= 90.0


@pytest.mark.parametrize("stage, module, name", [("order", order_stage, "S-9"), ("robot", robot_stage, "S-3")])
def test_the_stage_hands_its_whole_budget_to_the_wrapper(stage, module, name, monkeypatch):
    limits = []
    real = cpsat.solve

    def recording(model, time_limit_s, started, **kwargs):
        limits.append(time_limit_s)
        return real(model, time_limit_s, started, **kwargs)

    monkeypatch.setattr(cpsat, "solve", recording)
    r = module.solve_exact(stage_input(generate(name, "hai", 1), stage), time_limit_s=1.0)
    assert limits == [1.0]
    assert r.status in ("OPTIMAL", "FEASIBLE") and r.objective is not None  # the heuristic stands if CP-SAT ran short


def test_infeasible_inputs_say_why():
    too_many = OrderStageInput(tuple((f"O{i}", frozenset({"A"})) for i in range(5)), (("W0", 2),), waves=2)
    r = order_stage.solve_exact(too_many)
    assert r.status == "INFEASIBLE" and "5 orders but only 4 slots" in r.reason
    short = ToteStageInput(((("W0", 0), (("A", 9),)),), (StageTote("T0", "A", 5, {"W0": 10.0}),))
    for result in (tote_stage.solve_exact(short), tote_stage.solve_g3(short)):
        assert result.status == "INFEASIBLE" and "'A' needs 9 units" in result.reason
    task = RobotTask("T0", (0.0, 0.0), 5.0, (0.0, -3.0), 5.0)
    r = robot_stage.solve_exact(RobotStageInput((task,), (), 1, 1.0))
    assert r.status == "INFEASIBLE" and "no robots" in r.reason


def test_robot_routes_are_checked_for_capacity_and_order():
    tasks = (RobotTask("T0", (0.0, 0.0), 1.0, (0.0, 3.0), 1.0), RobotTask("T1", (1.0, 0.0), 1.0, (0.0, 3.0), 1.0))
    inp = RobotStageInput(tasks, (("R0", (0.0, 0.0)),), capacity=1, v_floor_mps=1.0)
    assert evaluate_robot(inp, {"R0": [("P", 0), ("D", 0), ("P", 1), ("D", 1)]}) == pytest.approx(
        1 + 3 + 1 + 4 + 1 + 4 + 1
    )
    with pytest.raises(StageInputError, match="capacity"):
        evaluate_robot(inp, {"R0": [("P", 0), ("P", 1), ("D", 0), ("D", 1)]})
    with pytest.raises(StageInputError, match="does not hold"):
        evaluate_robot(inp, {"R0": [("D", 0), ("P", 0), ("P", 1), ("D", 1)]})
    with pytest.raises(StageInputError, match="never carried"):
        evaluate_robot(inp, {"R0": [("P", 0), ("D", 0)]})


def test_small_robot_stage_is_solved_to_optimality():
    tasks = (RobotTask("T0", (0.0, 0.0), 1.0, (0.0, 3.0), 1.0), RobotTask("T1", (4.0, 0.0), 1.0, (0.0, 3.0), 1.0))
    inp = RobotStageInput(tasks, (("R0", (0.0, 0.0)), ("R1", (4.0, 1.0))), capacity=2, v_floor_mps=1.0)
    r = robot_stage.solve_exact(inp, time_limit_s=600)  # stops at the proven optimum, long before
    assert r.status == "OPTIMAL"
    # R1 takes T1 (1 + 1 + 7 + 1 = 10 s) while R0 takes T0 (0 + 1 + 3 + 1 = 5 s).
    assert r.objective == pytest.approx(10.0)


@pytest.mark.slow
def test_cli_solve_json_and_bad_limit():
    run = lambda *a: subprocess.run([sys.executable, "-m", "olsf.cli", "solve", *a], capture_output=True, text=True)
    # a budget far above what S-2 needs: CP-SAT stops once it proves the optimum, so the
    # OPTIMAL below does not depend on how busy the machine is
    proc = run("S-2", "--stage", "order", "--json", "--time-limit", "600")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert {"objective", "status", "bound", "gap", "solution"} <= set(out)
    assert isinstance(out["solve_s"], float)  # reported, never compared with a clock
    assert out["status"] == "OPTIMAL"
    proc = run("S-2", "--stage", "robot", "--method", "g3-rule")
    assert proc.returncode == 0 and "robot stage, g3-rule: HEURISTIC" in proc.stdout and not proc.stderr
    proc = run("S-2", "--stage", "robot", "--method", "g3")  # the deprecated spelling: the same rule, a warning
    assert proc.returncode == 0 and "robot stage, g3-rule: HEURISTIC" in proc.stdout
    assert "--method g3 is deprecated, use --method g3-rule" in proc.stderr
    proc = run("S-2", "--stage", "robot", "--method", "r3", "--json")
    assert json.loads(proc.stdout)["method"] == "r3-rule"
    proc = run("S-2", "--stage", "order", "--time-limit", "0")
    assert proc.returncode == 2 and "--time-limit" in proc.stderr


@pytest.mark.parametrize("system", ["hai", "exotec"])
def test_rolling_horizon_policy_runs_feasibly(tmp_path, system):
    from trace_checker import check_trace

    from olsf.policies.registry import PolicyOptions, make_policy
    from olsf.simulator.simulation import Simulation

    sim = Simulation(generate("S-4", system, 2), make_policy("cpsat-rh", PolicyOptions(time_limit_s=0.05)), trace=True)
    summary = sim.run()
    sim.write_trace(tmp_path / "t.jsonl")
    assert check_trace(tmp_path / "t.jsonl")["z_final"] == summary.z_final >= summary.lb_z
    assert summary.orders_done == summary.orders
