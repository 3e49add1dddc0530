"""``olsf``: the one command-line entry point for every job.

Exit codes: 0 done, 2 bad input (a message naming the field or rule), 1 a run that could
not finish (for example a policy that stalls the warehouse). Never a traceback.

Each command is a module of this package with ``add_parser(sub)`` (its options) and the
function it runs; this one only gathers them and turns errors into exit codes.
"""

from __future__ import annotations

import argparse
import sys

from olsf.cli import bench, expert, instance, models, serve, simulate, solve, train, view
from olsf.cli.common import BAD_INPUT, RUN_FAILED
from olsf.cli.options import UsageError
from olsf.policies.learned.model_store import ModelStoreError
from olsf.policies.registry import UnknownPolicy
from olsf.simulator import instance_io, instances
from olsf.simulator.feasibility import InfeasibleDecision
from olsf.simulator.simulation import Stall

#: the commands, in the order ``olsf --help`` lists them
COMMANDS = (instance, simulate, serve, view, solve, expert, train, bench, models)


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """Every command's parser; for a command line ``argv`` that is not ``olsf train ...``,
    the trainers' options are left out (building them imports torch and the env)."""
    parser = argparse.ArgumentParser(
        prog="olsf", description="Order-fulfillment decisions for tote-handling robot warehouses."
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for command in COMMANDS:
        if command is train:
            train.add_parser(sub, trainers=argv is None or argv[:1] == ["train"])
        else:
            command.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser(argv).parse_args(argv)
    args.argv = argv  # recorded with results, as typed
    try:
        return args.func(args)
    except (instance_io.InstanceError, instances.UnknownInstanceSet, UnknownPolicy, UsageError, ModelStoreError) as exc:
        print(f"olsf: error: {exc}", file=sys.stderr)
        return BAD_INPUT
    except (InfeasibleDecision, Stall) as exc:
        print(f"olsf: run failed: {exc}", file=sys.stderr)
        return RUN_FAILED
    except BrokenPipeError:  # the reader went away (| head): nothing left to say
        return 0
    except OSError as exc:
        print(f"olsf: error: {exc.filename or ''}: {exc.strerror}", file=sys.stderr)
        return BAD_INPUT
    except KeyboardInterrupt:
        print("olsf: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
