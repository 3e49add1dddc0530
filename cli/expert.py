"""``olsf expert``: imitation data, from exact stage solutions or C-SGH's own choices online."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from olsf.cli.common import add_profile, command_line, profile
from olsf.cli.options import UsageError
from olsf.simulator import instances
from olsf.simulator.domain import SYSTEMS
from olsf.simulator.seeds import TRAINING, VALIDATION
from olsf.stages.spec import STATIC_STAGE_NAMES


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "expert", help="expert construction sequences from exact stage solutions (for imitation learning)"
    )
    p.add_argument(
        "--online",
        action="store_true",
        help="record the tuned C-SGH's tote, hold and robot choices in episodes instead (the tote and hold "
        "heads' data; the robot head's with `olsf train imitate --stage robot --source online`)",
    )
    p.add_argument("--instances", default=None, help="sets (default S-1..S-9; --online: L-1..L-8)")
    p.add_argument("--system", choices=SYSTEMS, required=True, help="robot system")
    p.add_argument(
        "--per-instance",
        type=int,
        default=None,
        help=f"training instances per set, seeds from {TRAINING.start} (default 111: ~1,000 in all; --online: 6)",
    )
    p.add_argument(
        "--val-per-instance",
        type=int,
        default=None,
        help=f"validation instances per set, seeds from {VALIDATION.start} (default a third; --online: 2)",
    )
    p.add_argument("--time-limit", type=float, default=2.0, help="CP-SAT seconds per stage solve (default 2)")
    p.add_argument(
        "--stages",
        default=None,
        help=f"stages to record, comma list (default {','.join(STATIC_STAGE_NAMES)}: the static stages solved; "
        "--online: tote,hold,robot)",
    )
    p.add_argument(
        "--acting",
        default=None,
        metavar="POLICY",
        help="--online --stages robot: the learned policy whose robot trips are carried out while C-SGH labels "
        "its own on a fork of each decision (DAgger: labels in the states the head leads to; e.g. bq@family)",
    )
    p.add_argument("--store", default=None, help="--acting: the model store (default: the installed one)")
    add_profile(p, trainable=True)
    p.add_argument("--workers", type=int, default=0, help="parallel processes (default: one per core)")
    p.add_argument("--out", default=None, help="output folder (default runs/expert; --online: runs/online)")
    p.add_argument("--quiet", action="store_true", help="no progress bar (--online)")
    p.set_defaults(func=cmd_expert)


def cmd_expert(args: argparse.Namespace) -> int:
    from olsf.training.expert import generate_experts

    if args.online:
        return cmd_expert_online(args)
    if args.acting is not None or args.store is not None:
        raise UsageError("--acting and --store are for --online --stages robot (DAgger), not exact solves")
    names = instances.expand_names(args.instances or "S-1..S-9")
    bad = [n for n in names if not n.startswith("S-")]
    if bad:
        raise UsageError(f"expert trajectories come from the small sets S-1..S-9, not {', '.join(bad)}")
    if args.per_instance is None:
        args.per_instance = 111
    if args.per_instance < 1 or args.time_limit <= 0:
        raise UsageError("--per-instance must be >= 1 and --time-limit > 0")
    val = args.per_instance // 3 if args.val_per_instance is None else args.val_per_instance
    stages = _stages(args.stages, STATIC_STAGE_NAMES)
    spec = profile(args)  # training data: never the held-out corner
    manifest = generate_experts(
        names,
        args.system,
        args.per_instance,
        val,
        Path(args.out or "runs/expert"),
        workers=args.workers or os.cpu_count() or 1,
        time_limit_s=args.time_limit,
        profile=spec,
        stages=stages,
    )
    for stage, splits in manifest["counts"].items():
        for split, c in splits.items():
            print(
                f"{args.system} {stage:5s} {split:5s}: {c['instances']} instances, {c['steps']} steps,"
                f" status {c['status']}"
            )
    print(f"written to {args.out or 'runs/expert'}/{args.system}/ (manifest.json)")
    return 0


def _stages(given: str | None, known: tuple[str, ...]) -> tuple[str, ...]:
    """The ``--stages`` list (``known`` where not given), in the pipeline's order; exit 2 naming the known ones."""
    if given is None:
        return known
    stages = tuple(filter(None, (s.strip() for s in given.split(","))))
    if not stages or any(s not in known for s in stages):
        raise UsageError(f"--stages {given!r}: known stages {', '.join(known)}")
    return tuple(s for s in known if s in stages)


def cmd_expert_online(args: argparse.Namespace) -> int:
    from olsf.policies.learned.model_store import DEFAULT_STORE
    from olsf.training.imitation.online import ONLINE_STAGES, acting_pipeline, generate_online

    names = instances.expand_names(args.instances or "L-1..L-8")
    per = 6 if args.per_instance is None else args.per_instance
    val = 2 if args.val_per_instance is None else args.val_per_instance
    if per < 1 or val < 1:
        raise UsageError("--per-instance and --val-per-instance must be >= 1")
    out = args.out or "runs/online"
    stages = _stages(args.stages, ONLINE_STAGES)
    store = args.store or DEFAULT_STORE
    if args.acting is not None:
        if stages != ("robot",):
            raise UsageError("--acting: DAgger is for the robot stage alone (add --stages robot)")
        try:
            acting_pipeline(args.acting, store, args.system)  # loads before any episode runs
        except ValueError as exc:
            raise UsageError(f"--acting: {exc}") from None
    elif args.store is not None:
        raise UsageError("--store names the model store of --acting's policy; without --acting it is not read")
    manifest = generate_online(
        args.system,
        names,
        TRAINING.take(per),
        VALIDATION.take(val),
        out,
        workers=args.workers or os.cpu_count() or 1,
        progress=not args.quiet,
        command=command_line(args),
        profile=profile(args),  # training data: never the held-out corner
        stages=stages,
        acting=args.acting,
        store=store,
    )
    for stage, splits in manifest["counts"].items():
        for split, c in splits.items():
            print(f"{args.system} {stage:5s} {split:5s}: {c['samples']} samples of {c['steps']} choices")
    print(f"written to {out}/{args.system}/ (manifest.json)")
    return 0
