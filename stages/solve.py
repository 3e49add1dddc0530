"""One entry point for every stage and its exact and heuristic methods: extract the stage input, run the method.

Every method of a stage solves the same input: the tote stage takes its bins from the
C-SGH order-stage solution, the robot stage its tasks from the C-SGH tote-stage solution
(the retrievals of wave 0), so that a heuristic and the exact solver are compared on one
problem. The learned heads' method (``bq``) runs on the same input, one layer up
(:mod:`olsf.policies.learned.stage_solve`).
"""

from __future__ import annotations

from dataclasses import replace

from olsf.simulator.domain import Instance
from olsf.stages import order_stage, robot_stage, tote_stage
from olsf.stages.problems import (
    OrderStageInput,
    RobotStageInput,
    SolveResult,
    ToteStageInput,
    order_stage_input,
    robot_stage_input,
    tote_stage_input,
)
from olsf.stages.spec import RENAMED_METHODS, SOLVE_METHODS, static_stage

METHODS = SOLVE_METHODS
#: each static stage's solvers (``olsf.stages.spec.STATIC_STAGE_NAMES``): ``solve_exact``,
#: ``METHODS`` (its stage rules by name) and ``solve_csgh``
SOLVERS = {"order": order_stage, "tote": tote_stage, "robot": robot_stage}


def stage_input(instance: Instance, stage: str) -> OrderStageInput | ToteStageInput | RobotStageInput:
    orders = order_stage_input(instance)
    if stage == "order":
        return orders
    totes = tote_stage_input(instance, order_stage.solve_csgh(orders).solution)
    if stage == "tote":
        return totes
    return robot_stage_input(instance, tote_stage.solve_csgh(totes).solution["uses"])


def run_method(stage: str, method: str, inp, time_limit_s: float = 10.0) -> SolveResult:
    """``method`` (``exact``, a stage rule, or the stage module's own key for it: ``r3``) on ``inp``."""
    module = SOLVERS[static_stage(stage).name]
    if method == "exact":
        return module.solve_exact(inp, time_limit_s)
    return module.METHODS[method.removesuffix("-rule")](inp)


def solve(instance: Instance, stage: str, method: str = "exact", time_limit_s: float = 10.0) -> SolveResult:
    """``method`` of :data:`METHODS` (a deprecated spelling, ``r3``, as its new name) on
    ``stage`` of ``instance``; the result names the method as :data:`METHODS` does."""
    static_stage(stage)  # raises for a stage without a static problem
    method = RENAMED_METHODS.get(method, method)
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; known: {', '.join(METHODS)}")
    return replace(run_method(stage, method, stage_input(instance, stage), time_limit_s), method=method)
