"""Method ``bq`` of ``olsf solve``: one head alone on a static stage input."""

from __future__ import annotations

import time
from pathlib import Path

from features.order import OrderSubproblem
from features.robot import RobotSubproblem
from features.tote import ToteSubproblem
from training.stages.problems import (
    SolveResult,
    check_order,
    check_tote,
    evaluate_order,
    evaluate_robot,
    evaluate_tote,
)

from . import decode
from .runtime import StageModel
from .store import DEFAULT_STORE


def _order(inp):
    sub = OrderSubproblem.from_input(inp)
    return sub, lambda s: evaluate_order(inp, s.assignment(inp.bins))


def _tote(inp):
    return ToteSubproblem.from_input(inp), lambda s: evaluate_tote(inp, s.uses)


def _robot(inp):
    return RobotSubproblem.from_input(inp), lambda s: evaluate_robot(inp, s.routes)


BUILD = {"order": _order, "tote": _tote, "robot": _robot}


def solution_of(stage: str, inp, sub):
    if stage == "order":
        assignment = sub.assignment(inp.bins)
        check_order(inp, assignment)
        return evaluate_order(inp, assignment), assignment
    if stage == "tote":
        check_tote(inp, sub.uses)
        moves, travel = evaluate_tote(inp, sub.uses)
        return moves, {"uses": sorted(sub.uses), "travel_s": travel}
    return evaluate_robot(inp, sub.routes), sub.routes


def solve_bq(stage: str, inp, model: StageModel | None = None, *, system: str | None = None,
             store: str | Path = DEFAULT_STORE, beam: int = 1) -> SolveResult:  # fmt: skip
    if model is None:
        model = StageModel.load(store, system, stage)
    started = time.perf_counter()
    sub, score = BUILD[stage](inp)
    sub = decode.beam(sub, model, beam, score)
    objective, solution = solution_of(stage, inp, sub)
    return SolveResult(stage, "bq", "HEURISTIC", objective, None, time.perf_counter() - started, solution)
