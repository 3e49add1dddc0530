"""``olsf simulate``: one episode of a policy (or of a running decision service), its summary printed."""

from __future__ import annotations

import argparse
import json
import os
import sys
from typing import Any

from olsf.cli.common import RUN_FAILED, add_profile, channel, member
from olsf.cli.options import UsageError
from olsf.policies.registry import REGISTRY, check_name
from olsf.simulator.domain import SYSTEMS


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("simulate", help="run one episode and print its summary")
    p.add_argument("instance", metavar="INSTANCE", help="instance set name (L-3) or instance JSON file")
    p.add_argument("--policy", default="csgh", help=f"policy: {', '.join(REGISTRY)}, remote (default csgh)")
    p.add_argument("--system", choices=SYSTEMS, default=None, help="robot system for a set name (default hai)")
    p.add_argument("--seed", type=int, default=0, help="instance generator seed for a set name, and the policy's seed")
    p.add_argument("--trace", metavar="FILE.jsonl", help="write the event trace (olsf-trace/1)")
    p.add_argument("--progress", action="store_true", help="a bar of orders done (long shifts: XL)")
    add_profile(p)
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.add_argument(
        "--channel",
        default=None,
        help="with --policy bq or bq-order: the model-store channel (default current; a site's own "
        "model: olsf train site --name NAME)",
    )
    p.add_argument(
        "--time-limit", type=float, default=None, help="solver seconds per stage and epoch (cpsat-rh; default 0.05)"
    )
    p.add_argument(
        "--url", default=None, help="with --policy remote: the decision service, http://HOST:PORT or grpc://HOST:PORT"
    )
    p.add_argument(
        "--warehouse",
        default=None,
        help="with --policy remote: the warehouse id to register (default sim-NAME-SYSTEM-SEED)",
    )
    p.set_defaults(func=cmd_simulate)


def cmd_simulate(args: argparse.Namespace) -> int:
    from olsf.cli.episode import load_instance, simulate

    if args.policy == "remote":
        return _simulate_remote(args)
    if args.url is not None:
        raise UsageError("--url goes with --policy remote")
    check_name(args.policy)
    inst = load_instance(args.instance, system=args.system, seed=args.seed, profile=member(args))
    if args.time_limit is not None and args.time_limit <= 0:
        raise UsageError("--time-limit must be > 0 seconds")
    summary = simulate(
        inst,
        args.policy,
        seed=args.seed,
        trace_path=args.trace,
        time_limit_s=args.time_limit,
        progress=args.progress,
        channel=channel(args),
    )
    return _print_summary({**summary.as_dict(), "policy": args.policy}, args)


def _simulate_remote(args: argparse.Namespace) -> int:
    """The simulator as the WMS of a running decision service (docs/service.md)."""
    from olsf.cli.episode import load_instance

    if not args.url:
        raise UsageError("--policy remote needs --url http://HOST:PORT (REST) or grpc://HOST:PORT (gRPC)")
    try:
        from olsf.service.remote import RemoteError, connect, simulate_remote
    except ImportError as exc:
        raise UsageError(f"--policy remote needs the serve extra (pip install '.[serve]'): {exc}") from None
    try:
        connect(args.url).close()
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    inst = load_instance(args.instance, system=args.system, seed=args.seed, profile=member(args))
    api_key = os.environ.get("OLSF_API_KEY") or None
    try:
        run = simulate_remote(
            inst, args.url, seed=args.seed, warehouse_id=args.warehouse, api_key=api_key, trace_path=args.trace
        )
    except RemoteError as exc:
        print(f"olsf: the service failed: {exc}", file=sys.stderr)
        return RUN_FAILED
    return _print_summary(run.as_dict(), args)


def _print_summary(summary: dict[str, Any], args: argparse.Namespace) -> int:
    """``summary``: a summary's JSON form (``Summary.as_dict``) and what the run adds, in print order."""
    if args.json:
        print(json.dumps(summary))
    else:
        width = max(map(len, summary))
        for key, value in summary.items():
            print(f"{key:<{width}}  {value}")
        if args.trace:
            print(f"trace written to {args.trace}")
    return 0
