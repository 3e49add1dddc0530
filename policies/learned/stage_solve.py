"""Method ``bq`` of ``olsf solve``: one head alone on a static stage input."""

from __future__ import annotations

import time
from pathlib import Path

from olsf.features.spec import subproblem_of
from olsf.policies.learned import decode
from olsf.policies.learned.model_store import DEFAULT_STORE
from olsf.policies.learned.onnx_head import OnnxHead
from olsf.stages.problems import (
    SolveResult,
    check_order,
    check_tote,
    evaluate_order,
    evaluate_robot,
    evaluate_tote,
)


def ranking(stage: str, inp, sub):
    """What decoding ranks finished solutions by: tote moves (order stage); moves, then robot
    seconds (tote stage); makespan (robot stage). Lower is better."""
    if stage == "order":
        return evaluate_order(inp, sub.assignment())
    if stage == "tote":
        return evaluate_tote(inp, sub.uses)
    return evaluate_robot(inp, sub.routes)


def solution_of(stage: str, inp, sub):
    """(primary objective, solution in the stage solvers' format), checked by the stage's own rules."""
    if stage == "order":
        assignment = sub.assignment()
        check_order(inp, assignment)
        return evaluate_order(inp, assignment), assignment
    if stage == "tote":
        check_tote(inp, sub.uses)
        moves, travel = evaluate_tote(inp, sub.uses)
        return moves, {"uses": sorted(sub.uses), "travel_s": travel}
    return evaluate_robot(inp, sub.routes), sub.routes


def solve_bq(
    stage: str,
    inp,
    model: OnnxHead | None = None,
    *,
    system: str | None = None,
    store: str | Path = DEFAULT_STORE,
    beam: int = 1,
) -> SolveResult:
    if model is None:
        if system is None:
            raise ValueError("solve_bq loads the stage's head from the store: it needs the system")
        model = OnnxHead.load(store, system, stage)
    started = time.perf_counter()
    sub = decode.beam(subproblem_of(stage).from_input(inp), model, beam, lambda s: ranking(stage, inp, s))
    objective, solution = solution_of(stage, inp, sub)
    return SolveResult(stage, "bq", "HEURISTIC", objective, None, time.perf_counter() - started, solution)
