"""The order head under a deadline: it spends its share of the time left, and C-SGH's rule
opens the slots still free, so that a heavy first decision (64 slots at L-15) is whole and
in time; without a deadline nothing changes.

Time is a fake clock here (each reading one second later), given to the deadline, which
every check of it reads: so which question is the last the head answers is fixed, whatever
the machine's load."""

import pytest

from olsf.policies.learned import head_choosers
from olsf.policies.registry import make_policy
from olsf.simulator import transitions
from olsf.simulator.budget import Deadline
from olsf.simulator.feasibility import check
from olsf.simulator.instances import generate
from olsf.simulator.state import WarehouseState

STEP_S = 1.0


class FakeClock:
    def __init__(self):
        self.now = 0.0

    def monotonic(self) -> float:
        self.now += STEP_S
        return self.now


@pytest.fixture
def first_state():
    """The first decision of an L-3 shift: every order at the start arrived, every slot free."""
    instance = generate("L-3", "hai", 0)
    state = WarehouseState(instance)
    for order in instance.orders:
        if order.arrival_s == 0.0:
            transitions.arrive(state, order)
    return instance, state


def _opened(instance, state, name, deadline=None, clock=None):
    policy = make_policy(name, system=instance.system)
    policy.reset(instance, instance.seed)
    # the order head's share, the heads' checks between questions and the model runs' all read the deadline's clock
    due = None if clock is None else Deadline(clock.now + deadline, clock.monotonic)
    decision = policy.decide(state, due)
    check(state, decision)
    return decision, policy.last_timing, policy.last_parts


def test_without_a_deadline_the_head_opens_every_slot(first_state):
    instance, state = first_state
    decision, timing, parts = _opened(instance, state, "bq-order")
    assert "order_rule" not in timing and parts["order"] == "bq-order-head"
    assert len(decision.open_orders) == min(len(state.pending), sum(s.slots for s in instance.layout.stations))


def test_past_its_share_the_rule_opens_the_rest(first_state):
    instance, state = first_state
    whole, _, _ = _opened(instance, state, "bq-order")
    clock = FakeClock()
    # 40 readings of the fake clock left, 20 of them the head's: it answers some questions, not all
    cut, timing, parts = _opened(instance, state, "bq-order", deadline=40 * STEP_S, clock=clock)
    assert "order_rule" in timing and parts["order"] == "bq-order-head+csgh-rule"
    assert parts["tote"] == parts["hold"] == parts["robot"] == "csgh-rule"
    assert len(cut.open_orders) == len(whole.open_orders)  # every free slot still opens
    n_head = next(i for i, (a, b) in enumerate(zip(cut.open_orders, whole.open_orders)) if a != b)
    assert 0 < n_head < len(whole.open_orders)  # the head's first openings are its own, then the rule's


def test_with_no_share_left_the_order_stage_is_c_sghs(first_state, monkeypatch):
    """The share spent before the first question: every slot is the rule's, as C-SGH opens it."""
    instance, state = first_state
    monkeypatch.setattr(head_choosers, "ORDER_SHARE", 0.0)
    cut, timing, _ = _opened(instance, state, "bq-order", deadline=1e6, clock=FakeClock())
    csgh, _, _ = _opened(instance, state, "csgh")
    assert "order_rule" in timing
    assert cut.open_orders == csgh.open_orders
