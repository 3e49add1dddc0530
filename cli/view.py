"""``olsf view``: a trace (or two side by side) as one self-contained HTML replay page."""

from __future__ import annotations

import argparse

from olsf.cli.options import UsageError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("view", help="replay a trace (or two side by side) as one self-contained HTML page")
    p.add_argument("traces", nargs="+", metavar="TRACE.jsonl", help="a trace of olsf simulate --trace; two to compare")
    p.add_argument("--out", default="replay.html", help="the HTML file to write (default replay.html)")
    p.set_defaults(func=cmd_view)


def cmd_view(args: argparse.Namespace) -> int:
    """A self-contained HTML replay of one trace, or of two side by side (viewer/replay.py)."""
    from olsf.viewer.replay import TraceError, write_replay

    try:
        out = write_replay(args.traces, args.out)
    except TraceError as exc:
        raise UsageError(str(exc)) from None
    print(f"wrote {out}: open it in a browser (no network needed)")
    return 0
