"""``olsf bench``: policies over instance sets, systems and seeds; a CSV and a paired table."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from olsf.cli.common import add_profile, command_line, csv_items, profile
from olsf.cli.options import UsageError
from olsf.simulator import instances
from olsf.simulator.domain import SYSTEMS
from olsf.simulator.seeds import EVALUATION


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="run policies over instance sets, systems and seeds; write a CSV and a table")
    p.add_argument("--instances", default="L-1..L-15", help="sets, e.g. L-1..L-15 or S-1,S-3 (default L-1..L-15)")
    p.add_argument("--systems", default="hai,exotec", help="comma list (default hai,exotec)")
    p.add_argument("--policies", default="r3,g3,csgh", help="comma list (default r3,g3,csgh)")
    p.add_argument("--seeds", type=int, default=5, help="seeds per instance (default 5)")
    add_profile(p)
    p.add_argument(
        "--seed-base",
        type=int,
        default=EVALUATION.start,
        help=f"first seed (default {EVALUATION.start}; evaluation seeds end at {EVALUATION.stop - 1})",
    )
    p.add_argument("--workers", type=int, default=0, help="parallel processes (default: one per core)")
    p.add_argument(
        "--ray-address",
        default=None,
        help="run the episodes on this Ray cluster, olsf installed on its nodes ('local': start one here with"
        " --workers CPUs); the same rows as the process pool but for the wall-clock columns",
    )
    p.add_argument("--out", default="runs/bench", help="output folder (default runs/bench)")
    p.add_argument(
        "--time-limit", type=float, default=None, help="solver seconds per stage and epoch (cpsat-rh; default 0.05)"
    )
    p.add_argument(
        "--reference",
        default=None,
        help="policy the others are compared with, paired (default csgh if run, else the last)",
    )
    p.add_argument(
        "--replays",
        action="store_true",
        help="trace the first seed of every set and link a replay page (beside the reference's) in table.md",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_bench)


def cmd_bench(args: argparse.Namespace) -> int:
    from olsf.cli.sweep import Job, run_bench, trace_path, write_outputs

    names = instances.expand_names(args.instances)
    systems = csv_items(args.systems, SYSTEMS, "system")
    policies = csv_items(args.policies, None, "policy")
    if args.seeds < 1:
        raise UsageError("--seeds must be >= 1")
    seeds = range(args.seed_base, args.seed_base + args.seeds)
    if args.time_limit is not None and args.time_limit <= 0:
        raise UsageError("--time-limit must be > 0 seconds")
    if args.reference is not None and args.reference not in policies:
        raise UsageError(f"--reference {args.reference!r} is not among --policies ({', '.join(policies)})")
    reference = args.reference or ("csgh" if "csgh" in policies else policies[-1])
    spec = profile(args)
    out = Path(args.out)
    if args.replays and args.ray_address not in (None, "local"):
        raise UsageError("--replays writes traces where the runs are: use it with no --ray-address or 'local'")
    if args.replays:  # the first seed of every set traced, for the replay pages
        (out / "traces").mkdir(parents=True, exist_ok=True)

    def trace(s, n, p, seed):
        return str(trace_path(out, s, n, p)) if args.replays and seed == seeds[0] else None

    jobs = [
        Job(n, s, p, seed, args.time_limit, spec, trace(s, n, p, seed))
        for s in systems
        for n in names
        for seed in seeds
        for p in policies
    ]
    workers = args.workers or os.cpu_count() or 1
    rows = run_bench(jobs, workers=workers, progress=not args.quiet, ray_address=args.ray_address)
    command = command_line(args)
    table = write_outputs(rows, out, names, systems, policies, command, reference)
    print(table.read_text())
    print(f"results in {args.out}/ (results.csv, table.md)")
    return 0
