"""No policy reads the future: the orders that arrive after a time T change no decision made
before T, for every registered policy on both systems. A policy that peeks (at the
instance it is reset with, or at the state's orders not yet arrived) is caught: the guard
can fail.

The future is changed where a peeking policy would notice: every order arriving after T
asks for other SKUs (the lines of another seed's orders) and comes at another time."""

from __future__ import annotations

import contextlib
import dataclasses

import pytest
from ortools.sat.python import cp_model

from olsf.policies.compose import csgh
from olsf.policies.registry import REGISTRY, PolicyOptions, make_policy
from olsf.simulator.domain import Decision, Instance
from olsf.simulator.instances import generate
from olsf.simulator.simulation import Simulation
from olsf.stages import cpsat

pytestmark = pytest.mark.slow  # every registered policy, twice per system

#: the share of the shift's arrivals before T
BEFORE = 0.4


def _other_future(instance: Instance, t_cut: float) -> Instance:
    """``instance`` with every order arriving after ``t_cut`` replaced: another seed's lines,
    arriving a little later (each still after ``t_cut``)."""
    other = generate(instance.name, instance.system, instance.seed + 101)
    lines = [o.lines for o in other.orders]
    orders = tuple(
        o if o.arrival_s <= t_cut else dataclasses.replace(o, lines=lines[i % len(lines)], arrival_s=o.arrival_s + 1.0)
        for i, o in enumerate(instance.orders)
    )
    return dataclasses.replace(instance, orders=orders)


class Past(Exception):
    """The episode reached T: what came before is all the guard compares."""


class Before:
    """Keeps the decisions ``inner`` makes before ``t_cut``, with the time they were made."""

    def __init__(self, inner, t_cut: float):
        self.inner, self.t_cut, self.name = inner, t_cut, inner.name
        self.decisions: list[tuple[float, Decision]] = []

    def reset(self, instance, seed):
        self.inner.reset(instance, seed)

    def decide(self, state, deadline=None):
        if state.now >= self.t_cut:
            raise Past
        decision = self.inner.decide(state, deadline)
        self.decisions.append((state.now, decision))
        return decision


def decisions_before(policy, instance: Instance, t_cut: float) -> list:
    recorder = Before(policy, t_cut)
    with contextlib.suppress(Past):
        Simulation(instance, recorder, seed=0).run()
    return recorder.decisions


def _cut(instance: Instance) -> float:
    later = sorted(o.arrival_s for o in instance.orders if o.arrival_s > 0)
    return later[int(BEFORE * len(later))]


def _units(orders) -> int:
    return sum(line.qty for order in orders for line in order.lines)


def _keep_back(decision: Decision, signal: int) -> Decision:
    """The decision less one of its openings, which one set by ``signal`` (none: the last index)."""
    opened = decision.open_orders
    i = signal % (len(opened) + 1)
    return dataclasses.replace(decision, open_orders=opened[:i] + opened[i + 1 :])


class PeeksAtTheInstance:
    """C-SGH, keeping back an opening chosen by the units the shift's later orders ask for,
    read off the instance it is reset with."""

    name = "peeks-at-the-instance"

    def __init__(self):
        self.inner = csgh()

    def reset(self, instance, seed):
        self.inner.reset(instance, seed)
        self.signal = _units(o for o in instance.orders if o.arrival_s > 0)

    def decide(self, state, deadline=None):
        return _keep_back(self.inner.decide(state, deadline), self.signal)


class PeeksAtTheState:
    """C-SGH, keeping back an opening chosen by the units the orders still to come ask for,
    read off the state."""

    name = "peeks-at-the-state"

    def __init__(self):
        self.inner = csgh()

    def reset(self, instance, seed):
        self.inner.reset(instance, seed)

    def decide(self, state, deadline=None):
        future = [o.order for o in state.orders.values() if o.status == "future"]
        return _keep_back(self.inner.decide(state, deadline), _units(future))


def _guarded(policy_factory, system: str) -> tuple[list, list]:
    instance = generate("L-1", system, 0)
    t_cut = _cut(instance)
    changed = _other_future(instance, t_cut)
    assert changed.orders != instance.orders
    return decisions_before(policy_factory(), instance, t_cut), decisions_before(policy_factory(), changed, t_cut)


def _solve_on_deterministic_time(model, time_limit_s, started, *, workers=1, seed=0, core=False):
    """stages.cpsat.solve on CP-SAT's deterministic time instead of the wall clock: cpsat-rh's
    robot stage runs to its limit on hai (docs/stages.md), so on a wall-clock budget its
    decisions differ from run to run with the machine's load alone, future or not."""
    solver = cp_model.CpSolver()
    solver.parameters.max_deterministic_time = 0.2
    solver.parameters.num_search_workers = workers
    solver.parameters.random_seed = seed
    solver.parameters.optimize_with_core = core
    return solver, cpsat.STATUS.get(solver.Solve(model), "UNKNOWN")


@pytest.mark.parametrize("system", ["hai", "exotec"])
@pytest.mark.parametrize("name", sorted(REGISTRY))
def test_no_registered_policy_reads_the_future(name, system, monkeypatch):
    options = None
    if name == "cpsat-rh":
        monkeypatch.setattr(cpsat, "solve", _solve_on_deterministic_time)
        options = PolicyOptions(time_limit_s=60.0)
    before, after = _guarded(lambda: make_policy(name, options, system=system), system)
    assert len(before) > 5  # decisions were made before T
    assert before == after


@pytest.mark.parametrize("leaky", [PeeksAtTheInstance, PeeksAtTheState])
def test_a_policy_that_peeks_is_caught(leaky):
    for system in ("hai", "exotec"):
        before, after = _guarded(leaky, system)
        assert before != after, system
