"""One deadline type on one clock (simulator/budget.py): the checks read the deadline's own
clock, so a fake one here fixes every reading."""

import math

from olsf.simulator.budget import NO_DEADLINE, Deadline


class Clock:
    def __init__(self, now: float = 100.0):
        self.now = now

    def __call__(self) -> float:
        return self.now


def test_a_deadline_is_due_at_its_instant_on_its_clock():
    clock = Clock()
    due = Deadline.within(2.0, clock=clock)
    assert due == Deadline(102.0, clock) and due.left() == 2.0 and not due.expired()
    clock.now = 102.0
    assert due.expired() and due.left() == 0.0
    clock.now = 200.0
    assert due.left() == 0.0  # never negative


def test_a_share_is_of_the_time_left_from_now():
    clock = Clock()
    due = Deadline(110.0, clock)
    clock.now = 104.0
    half = due.share(0.5)
    assert half.instant == 107.0 and half.clock is clock
    assert due.share(0.0).expired()
    assert due.earlier(4.0).instant == 106.0


def test_no_deadline_never_expires_and_stays_none():
    none = NO_DEADLINE
    assert not none.bounded and not none.expired() and none.left() == math.inf
    assert none.share(0.5) is none and none.earlier(1.0) is none
