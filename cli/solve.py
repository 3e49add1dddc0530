"""``olsf solve``: one decision stage of an instance, solved exactly, by a static stage rule or by its head."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys

from olsf.cli.common import RUN_FAILED
from olsf.cli.options import UsageError
from olsf.policies.learned.model_store import DEFAULT_STORE
from olsf.simulator.domain import SYSTEMS
from olsf.stages.spec import RENAMED_METHODS, SOLVE_METHODS, STATIC_STAGE_NAMES

#: ``olsf solve --method``: the stages layer's methods, and the stage's learned head
METHODS = (*SOLVE_METHODS, "bq-head")
#: the spellings before the methods were named apart from the online policies (deprecated)
RENAMED = {**RENAMED_METHODS, "bq": "bq-head"}


def _method(text: str) -> str:
    """A method's name; a deprecated spelling as its new name, with a warning."""
    if text in RENAMED:
        print(
            f"olsf: warning: --method {text} is deprecated, use --method {RENAMED[text]} (the static stage rule; "
            f"--policy {text} is the online policy)",
            file=sys.stderr,
        )
        return RENAMED[text]
    return text


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("solve", help="solve one decision stage of an instance, exactly or with a static stage rule")
    p.add_argument("instance", metavar="INSTANCE", help="instance set name (S-3) or instance JSON file")
    p.add_argument("--stage", choices=STATIC_STAGE_NAMES, required=True, help="decision stage (docs/stages.md)")
    p.add_argument(
        "--method",
        type=_method,
        choices=METHODS,
        default="exact",
        help="method (default exact: CP-SAT; r3-rule, g3-rule, csgh-rule: the stage's rule of that online policy, "
        "once on the static input; bq-head: the stage's learned head). The old spellings r3, g3, csgh, bq are "
        "deprecated aliases",
    )
    p.add_argument("--time-limit", type=float, default=10.0, help="seconds for the exact solver (default 10)")
    p.add_argument("--beam", type=int, default=1, help="with --method bq-head: beam width (default 1: greedy)")
    p.add_argument(
        "--store", default=str(DEFAULT_STORE), help="with --method bq-head: the model store (default model_store/)"
    )
    p.add_argument("--system", choices=SYSTEMS, default=None, help="robot system for a set name (default hai)")
    p.add_argument("--seed", type=int, default=0, help="instance generator seed for a set name")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    p.set_defaults(func=cmd_solve)


def cmd_solve(args: argparse.Namespace) -> int:
    from olsf.cli.episode import load_instance
    from olsf.stages.solve import solve, stage_input

    if args.time_limit <= 0:
        raise UsageError("--time-limit must be > 0 seconds")
    if args.beam < 1:
        raise UsageError("--beam must be >= 1")
    inst = load_instance(args.instance, system=args.system, seed=args.seed)
    if args.method == "bq-head":
        from olsf.policies.learned.stage_solve import solve_bq  # needs onnxruntime and a trained head

        inp = stage_input(inst, args.stage)
        result = dataclasses.replace(
            solve_bq(args.stage, inp, system=inst.system, store=args.store, beam=args.beam), method=args.method
        )
    else:
        result = solve(inst, args.stage, args.method, args.time_limit)
    if args.json:
        print(json.dumps(result.to_json()))
    else:
        gap = f"{100 * result.gap:.2f}%" if result.gap is not None else "-"
        print(
            f"{args.stage} stage, {args.method}: {result.status}  objective {result.objective}"
            f"  bound {result.bound}  gap {gap}  {result.solve_s:.3f} s"
        )
        if result.reason:
            print(f"  {result.reason}")
    return 0 if result.status != "INFEASIBLE" else RUN_FAILED
