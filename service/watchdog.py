"""A thread that stops a policy run that overran its deadline."""

from __future__ import annotations

import heapq
import itertools
import logging
import threading
from collections.abc import Callable

from olsf.simulator.budget import Deadline

log = logging.getLogger("olsf.service")


class Watchdog:
    """One thread that calls a callback when its deadline passes, unless disarmed before.

    It stops a runaway model run (``bq``'s ``cancel`` sets onnxruntime's ``RunOptions.terminate``).
    """

    def __init__(self) -> None:
        self._cv = threading.Condition()
        self._heap: list[tuple[float, int, Deadline]] = []  # (its instant, the token, the deadline)
        self._callbacks: dict[int, Callable[[], None]] = {}
        self._seq = itertools.count()
        self._running: int | None = None
        self._thread = threading.Thread(target=self._run, name="olsf-watchdog", daemon=True)
        self._thread.start()

    def arm(self, deadline: Deadline, callback: Callable[[], None]) -> int:
        """Call ``callback`` once ``deadline`` passed (never without a deadline); the token disarms it."""
        with self._cv:
            token = next(self._seq)
            if deadline.bounded:
                self._callbacks[token] = callback
                heapq.heappush(self._heap, (deadline.instant, token, deadline))
                self._cv.notify()
            return token

    def disarm(self, token: int) -> None:
        """After this returns the callback will not run (and is not running): a late cancel
        can never hit the next request's run."""
        with self._cv:
            self._callbacks.pop(token, None)
            while self._running == token:
                self._cv.wait()

    def _run(self) -> None:
        while True:
            with self._cv:
                while not self._heap:
                    self._cv.wait()
                _, token, deadline = self._heap[0]
                wait = deadline.left()
                if wait > 0:
                    self._cv.wait(wait)
                    continue
                heapq.heappop(self._heap)
                callback = self._callbacks.pop(token, None)
                self._running = token if callback is not None else None
            if callback is None:
                continue
            try:
                callback()
            except Exception:  # a failing cancel must not kill the watchdog
                log.exception("cancelling a policy run failed")
            finally:
                with self._cv:
                    self._running = None
                    self._cv.notify_all()
