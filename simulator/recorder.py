"""Attaches from outside the core: counts journeys, keeps decision times, writes the trace.

The trace (``olsf-trace/1``, docs/problem.md section 7) is JSON Lines: a header holding the
whole instance (so a trace can be checked with nothing else), the events sorted by start
time with ties in the order they happened, and a summary line. Wall-clock figures
(decision times) vary from run to run, so they stay out of the trace unless asked for:
the same instance, seed and policy then give the same trace, byte for byte.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from olsf.simulator.domain import Instance
from olsf.simulator.instance_io import to_json

TRACE_FORMAT = "olsf-trace/1"
WALL_CLOCK_KEYS = ("decision_ms_p50", "decision_ms_p99", "decision_ms_mean")


class Recorder:
    def __init__(self, *, trace: bool = False):
        self.tracing = trace
        self._events: list[tuple[float, int, dict[str, Any]]] = []
        self.journeys = {"retrieval": 0, "return": 0, "transfer": 0}
        self.decision_s: list[float] = []
        self.epochs = 0

    @property
    def z(self) -> int:
        """Tote journeys completed so far."""
        return sum(self.journeys.values())

    def emit(self, t: float, event: dict[str, Any]) -> None:
        if self.tracing:
            self._events.append((t, len(self._events), event))

    def journey(self, kind: str) -> None:
        self.journeys[kind] += 1

    def epoch(self) -> None:
        self.epochs += 1

    def decided(self, seconds: float) -> None:
        self.decision_s.append(seconds)

    def trace_lines(
        self, instance: Instance, policy: str, seed: int, summary: dict[str, Any], *, wall_clock: bool = False
    ):
        header = {"format": TRACE_FORMAT, "instance": to_json(instance), "policy": policy, "seed": seed}
        yield json.dumps(header, separators=(",", ":"))
        for _, _, event in sorted(self._events, key=lambda e: (e[0], e[1])):
            yield json.dumps(event, separators=(",", ":"))
        if not wall_clock:
            summary = {k: v for k, v in summary.items() if k not in WALL_CLOCK_KEYS}
        yield json.dumps({"type": "summary", **summary}, separators=(",", ":"))

    def write_trace(
        self, path: str | Path, instance: Instance, policy: str, seed: int, summary, *, wall_clock=False
    ) -> None:
        with open(path, "w") as fh:
            for line in self.trace_lines(instance, policy, seed, summary, wall_clock=wall_clock):
                fh.write(line + "\n")
