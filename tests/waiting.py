"""Waiting in tests for something to happen, with no clock under test.

A test waits for what it needs (a server started, a lease run out), failing at once when
whatever would bring it about has stopped. The one clock is ``HANG_GUARD_S``, ten minutes,
far above any start-up on a busy machine, so that a broken build cannot hang CI: never a
speed check (speed belongs in bench/).
"""

from __future__ import annotations

import time
from collections.abc import Callable

HANG_GUARD_S = 600.0


def wait_until(
    done: Callable[[], bool], what: str, *, alive: Callable[[], bool] = lambda: True, poll_s: float = 0.05
) -> None:
    """Until ``done()``; fails naming ``what`` if ``alive()`` turns False first, or on a hang."""
    guard = time.monotonic() + HANG_GUARD_S
    while not done():
        if not alive():
            raise AssertionError(f"{what}: what was to bring it about stopped")
        if time.monotonic() > guard:
            raise AssertionError(f"{what}: not in {HANG_GUARD_S / 60:.0f} minutes (a hang)")
        time.sleep(poll_s)
