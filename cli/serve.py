"""``olsf serve``: the decision service, REST and gRPC from one process (docs/service.md)."""

from __future__ import annotations

import argparse
import sys

from olsf.cli.common import RUN_FAILED
from olsf.cli.options import UsageError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("serve", help="run the decision service (REST and gRPC; settings from OLSF_* variables)")
    p.add_argument("--host", default=None, help="address to listen on (default 127.0.0.1; OLSF_HOST)")
    p.add_argument("--port", type=int, default=None, help="REST port (default 8080; OLSF_PORT)")
    p.add_argument("--grpc-port", type=int, default=None, help="gRPC port (default 50051; OLSF_GRPC_PORT)")
    p.add_argument(
        "--policy",
        default=None,
        help="bq-order (default: the best measured), csgh, bq, mappo, ippo, csgh-v1, g3, r3 (OLSF_POLICY)",
    )
    p.add_argument(
        "--redis-url", default=None, help="keep warehouses in Redis (OLSF_REDIS_URL); default: in this process only"
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="service processes over one Redis, sharing the REST port; worker i serves gRPC on grpc-port + i "
        "(default 1; OLSF_WORKERS)",
    )
    p.add_argument("--worker-index", type=int, default=None, help=argparse.SUPPRESS)  # set by the supervisor
    p.add_argument("--rest-fd", type=int, default=None, help=argparse.SUPPRESS)
    p.set_defaults(func=cmd_serve)


def cmd_serve(args: argparse.Namespace) -> int:
    """The decision service: REST and gRPC from one process, settings from OLSF_* (docs/service.md)."""
    try:
        from pydantic import ValidationError

        from olsf.service.errors import ServiceError
        from olsf.service.server import PolicyUnavailable, serve, supervise
        from olsf.service.settings import Settings
    except ImportError as exc:
        raise UsageError(f"olsf serve needs the serve extra (pip install '.[serve]'): {exc}") from None
    overrides = {
        k: v
        for k, v in {
            "host": args.host,
            "port": args.port,
            "grpc_port": args.grpc_port,
            "policy": args.policy,
            "redis_url": args.redis_url,
            "workers": args.workers,
        }.items()
        if v is not None
    }
    try:
        settings = Settings(**overrides)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"]) or "settings"
        raise UsageError(f"{where}: {first['msg']}") from None
    try:
        if settings.workers > 1 and args.worker_index is None:
            return supervise(settings)
        serve(settings, worker=args.worker_index, rest_fd=args.rest_fd)
    except ServiceError as exc:  # the store cannot be reached, say
        print(f"olsf: the service cannot start: {exc.message}", file=sys.stderr)
        return RUN_FAILED
    except (OSError, PolicyUnavailable) as exc:  # a port taken, models missing
        print(f"olsf: the service cannot start: {exc}", file=sys.stderr)
        return RUN_FAILED
    return 0
