"""The discrete-event core: a heap of ``(time, priority, seq, callback)``.

``seq`` is a monotonic counter, so events with equal time and priority run in the order
they were scheduled: runs are deterministic without any global state. Lower priority runs
first; the warehouse uses a higher one for its decision epoch so that every event of a
timestamp is applied before the policy decides.
"""

from __future__ import annotations

import heapq
import itertools
from collections.abc import Callable
from typing import Any

EVENT = 0
EPOCH = 1


class Engine:
    def __init__(self) -> None:
        self.now = 0.0
        self._heap: list[tuple[float, int, int, Callable[..., Any], tuple]] = []
        self._seq = itertools.count()
        self.steps = 0  # events run so far

    def schedule(self, t: float, callback: Callable[..., Any], *args: Any, priority: int = EVENT) -> None:
        if t < self.now:
            raise ValueError(f"cannot schedule in the past: {t} < now {self.now}")
        heapq.heappush(self._heap, (t, priority, next(self._seq), callback, args))

    def retime(self, new_time: Callable[[Callable[..., Any], tuple], float | None]) -> None:
        """Move scheduled events: ``new_time(callback, args)`` gives an event's new time (not
        in the past), or None to leave it. Ties keep their scheduling order."""
        moved = []
        for t, priority, seq, callback, args in self._heap:
            when = new_time(callback, args)
            if when is not None and when < self.now:
                raise ValueError(f"cannot move an event into the past: {when} < now {self.now}")
            moved.append((t if when is None else when, priority, seq, callback, args))
        heapq.heapify(moved)
        self._heap = moved

    def __len__(self) -> int:
        return len(self._heap)

    def step(self) -> None:
        t, _, _, callback, args = heapq.heappop(self._heap)
        self.now = t
        self.steps += 1
        callback(*args)

    def run(self, until: float | None = None) -> None:
        while self._heap and (until is None or self._heap[0][0] <= until):
            self.step()
