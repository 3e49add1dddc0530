"""Attaches from outside the core: counts journeys, keeps decision times, writes the trace.

The trace (``olsf-trace/1``, docs/problem.md section 7; its events and writer are
``trace.py``'s) is JSON Lines: a header holding the whole instance (so a trace can be
checked with nothing else), the events sorted by start time with ties in the order they
happened, and a summary line. Wall-clock figures (decision times) vary from run to run,
so they stay out of the trace unless asked for: the same instance, seed and policy then
give the same trace, byte for byte.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from olsf.simulator.domain import Instance
from olsf.simulator.instance_io import to_json
from olsf.simulator.trace import Events, TraceEvent, header, lines

WALL_CLOCK_KEYS = ("decision_ms_p50", "decision_ms_p99", "decision_ms_mean")


class Recorder:
    def __init__(self, *, trace: bool = False):
        self.tracing = trace
        self.events = Events()
        self.journeys = {"retrieval": 0, "return": 0, "transfer": 0}
        self.decision_s: list[float] = []
        self.epochs = 0

    @property
    def z(self) -> int:
        """Tote journeys completed so far."""
        return sum(self.journeys.values())

    def emit(self, event: TraceEvent) -> None:
        if self.tracing:
            self.events.add(event)

    def journey(self, kind: str) -> None:
        self.journeys[kind] += 1

    def epoch(self) -> None:
        self.epochs += 1

    def decided(self, seconds: float) -> None:
        self.decision_s.append(seconds)

    def trace_lines(
        self, instance: Instance, policy: str, seed: int, summary: dict[str, Any], *, wall_clock: bool = False
    ):
        if not wall_clock:
            summary = {k: v for k, v in summary.items() if k not in WALL_CLOCK_KEYS}
        yield from lines(header(to_json(instance), policy, seed), self.events.in_order(), summary)

    def write_trace(
        self, path: str | Path, instance: Instance, policy: str, seed: int, summary, *, wall_clock=False
    ) -> None:
        with open(path, "w") as fh:
            for line in self.trace_lines(instance, policy, seed, summary, wall_clock=wall_clock):
                fh.write(line + "\n")
