"""Running a CP-SAT model under a wall-clock budget and reading back what it proved."""

from __future__ import annotations

import time

from ortools.sat.python import cp_model

STATUS = {
    cp_model.OPTIMAL: "OPTIMAL",
    cp_model.FEASIBLE: "FEASIBLE",
    cp_model.INFEASIBLE: "INFEASIBLE",
    cp_model.MODEL_INVALID: "MODEL_INVALID",
    cp_model.UNKNOWN: "UNKNOWN",
}


def solve(
    model: cp_model.CpModel, time_limit_s: float, started: float, *, workers: int = 1, seed: int = 0, core: bool = False
):
    """Solve within what is left of ``time_limit_s`` since ``started`` (model building counts).

    One search worker by default: the result is then deterministic for a seed, and tables
    measure single-core decision times. ``core`` turns on core-based search, which proves
    the order stage's bounds far faster. Returns (solver, status name); a solver that did
    not search answers UNKNOWN and must not be asked for values or bounds.
    """
    solver = cp_model.CpSolver()
    left = time_limit_s - (time.perf_counter() - started)
    if left < 0.02:  # building the model used the budget up: report no search rather than overrun
        return solver, "UNKNOWN"
    solver.parameters.max_time_in_seconds = 0.9 * left
    solver.parameters.num_search_workers = workers
    solver.parameters.random_seed = seed
    solver.parameters.optimize_with_core = core
    status = solver.Solve(model)
    return solver, STATUS.get(status, "UNKNOWN")
