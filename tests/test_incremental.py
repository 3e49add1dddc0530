"""Incremental decisions make the same decisions: traces byte for byte, and kept views checked.

``data/trace_digests.json`` holds the sha256 (first 16 hex digits) of the trace file of
every registered policy on small instances of both systems and both order profiles, seed
0, recorded from the code before the tote stage kept anything between epochs (commit
2434de6); those of ``bq`` and ``bq-order`` again when their order head became version 5
(the same code, the shipped model changed), and hai's ``bq`` when its ``current`` channel
became the family's tote, hold and DAgger robot heads (issue 27); those of ``csgh-family`` when it was added
(commit f3e8021, the csgh pipeline on its own setting). A speed-up that changes one
decision changes a digest. ``cpsat-rh`` decides within a wall-clock budget, so it has one
case, where every solve ends well inside it; and it iterates sets of SKU names, so its
decisions follow the string hash seed: its case runs in a child process with
``PYTHONHASHSEED=0``.
"""

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from olsf.policies.compose import compose, csgh
from olsf.policies.csgh import CSGHTote
from olsf.policies.csgh_params import CSGHParams
from olsf.policies.kept_views import CHECK_ENV, StaleView, StationViews, counted_afresh
from olsf.policies.pipeline import Demand, Epoch, SkuPopularity
from olsf.policies.registry import REGISTRY, PolicyOptions, make_policy
from olsf.simulator import transitions
from olsf.simulator.domain import OrderOpen
from olsf.simulator.draft import DecisionDraft
from olsf.simulator.instances import generate
from olsf.simulator.simulation import Simulation
from olsf.simulator.state import WarehouseState, fcfs_key

DIGESTS = json.loads((Path(__file__).parent / "data" / "trace_digests.json").read_text())
PIPELINES = ("csgh", "csgh-v1", "bq", "bq-order", "mappo", "ippo")


def trace_digest(tmp_path, name, system, profile, policy) -> str:
    options = PolicyOptions(time_limit_s=5.0) if policy == "cpsat-rh" else None
    sim = Simulation(generate(name, system, 0, profile), make_policy(policy, options, system=system), trace=True)
    sim.run()
    sim.write_trace(tmp_path / "trace.jsonl")
    return hashlib.sha256((tmp_path / "trace.jsonl").read_bytes()).hexdigest()[:16]


def test_the_golden_set_covers_every_policy_system_and_profile():
    cases = [key.split("/") for key in DIGESTS]
    assert {policy for *_, policy in cases} == set(REGISTRY)
    assert {(system, profile) for _, system, profile, _ in cases} == {
        (s, p) for s in ("hai", "exotec") for p in ("default", "paper")
    }


@pytest.mark.parametrize("key", sorted(DIGESTS))
def test_traces_are_byte_identical_to_the_recorded_ones(key, tmp_path):
    if key.endswith("/cpsat-rh"):
        code = (
            f"import sys, pathlib; sys.path.insert(0, {str(Path(__file__).parent)!r}); import test_incremental as t; "
            f"print(t.trace_digest(pathlib.Path({str(tmp_path)!r}), *{key.split('/')!r}))"
        )
        env = {**os.environ, "PYTHONHASHSEED": "0"}
        child = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
        assert child.stdout.strip() == DIGESTS[key]
    else:
        assert trace_digest(tmp_path, *key.split("/")) == DIGESTS[key]


@pytest.mark.parametrize("policy", PIPELINES)
@pytest.mark.parametrize("system", ["hai", "exotec"])
@pytest.mark.parametrize("profile", ["default", "paper"])
def test_kept_views_equal_views_derived_afresh_every_epoch(policy, system, profile, monkeypatch, tmp_path):
    """The debug mode rebuilds every station's view at every epoch and raises on a difference."""
    monkeypatch.setenv(CHECK_ENV, "1")
    for name in ("S-3", "L-1"):
        assert trace_digest(tmp_path, name, system, profile, policy) == DIGESTS[f"{name}/{system}/{profile}/{policy}"]


def test_kept_views_hold_with_a_bounded_tote_stage(monkeypatch):
    monkeypatch.setenv(CHECK_ENV, "1")
    policy = csgh()
    policy.tote_stations = 2
    summary = Simulation(generate("L-5", "exotec", 0, "paper"), policy).run()
    assert summary.orders_done == summary.orders


def test_kept_views_follow_a_tote_picked_while_bound_for_another_station(monkeypatch):
    """A tote reserved for a transfer and queued again by an order opened at its station is
    picked there: the station it is bound for gets fewer units, and its view is rebuilt (on
    this shift the kept view missed it until the pick counted the destination too)."""
    monkeypatch.setenv(CHECK_ENV, "1")
    summary = Simulation(generate("L-14", "hai", 1, "paper"), csgh(), seed=1).run()
    assert summary.orders_done == summary.orders


def test_a_change_no_transition_counted_is_caught(tiny):
    """What keeps a view right is the station's version: a change made behind the
    transitions' back leaves a stale view, which the check reports."""
    state = WarehouseState(tiny)
    for order in tiny.orders:
        transitions.arrive(state, order)
    transitions.open_order(state, OrderOpen("O0", "W0"), 0.0)
    kept, checked = StationViews(check=False), StationViews(check=True)

    def uncovered(views: StationViews) -> dict[str, int]:
        draft = DecisionDraft(state)
        return views.of(draft)[0].uncovered(draft)

    assert uncovered(kept) == uncovered(checked) == {"A": 2, "B": 1}
    state.stations["W0"].need["C"] = 3  # not through a transition: the version stays
    assert uncovered(kept) == {"A": 2, "B": 1}
    with pytest.raises(StaleView, match="uncovered"):
        uncovered(checked)
    transitions.open_order(state, OrderOpen("O2", "W0"), 0.0)  # a counted change: the view is rebuilt
    assert uncovered(kept) == {"A": 2, "B": 3, "C": 6}


def test_the_transitions_keep_the_pending_line_free_slots_and_open_counts():
    """``pending_line``, ``slots_free`` and ``open_skus`` equal what the orders say, at every epoch of a shift."""
    sim = Simulation(generate("L-1", "hai", 0, "paper"), None)
    policy = csgh()
    policy.reset(sim.instance, 0)
    epochs = 0
    while sim.next_epoch():
        state = sim.state
        assert state.pending_line == sorted(fcfs_key(o) for o in state.pending.values())
        assert state.slots_free == sum(station.free_slots for station in state.stations.values())
        for station in state.stations.values():
            assert station.open_skus == counted_afresh(DecisionDraft(state), station)
        sim.submit(policy.decide(state))
        epochs += 1
    assert epochs > 100 and not sim.state.pending_line


def test_c_sghs_remembered_tote_choice_is_checked(tiny):
    """The stored tote chosen for a demand is remembered until the SKU's stored totes change
    (``stock_version``); changed behind the transitions' back, the check reports it."""
    state = WarehouseState(tiny)
    transitions.arrive(state, next(o for o in tiny.orders if o.id == "O0"))
    transitions.open_order(state, OrderOpen("O0", "W0"), 0.0)
    kept, checked = CSGHTote(CSGHParams()), CSGHTote(CSGHParams())
    checked.check = True

    def pick(chooser: CSGHTote) -> str:
        epoch = Epoch(DecisionDraft(state), [], SkuPopularity())
        demand = Demand(state.stations["W0"], "A", 2, (), tuple(state.available["A"]))
        return chooser.pick(epoch, demand).id

    assert pick(kept) == pick(checked) == "T0"  # the fullest: 5 units against 3
    state.totes["T1"].qty = 9  # not through a transition: the SKU's version stays
    assert pick(kept) == "T0"
    with pytest.raises(StaleView):
        pick(checked)


class CountingTote:
    """C-SGH's tote chooser, composed, counting the demands it is asked about."""

    def __init__(self, answers_from_demand: bool):
        self.inner, self.asked = CSGHTote(CSGHParams()), 0
        self.answers_from_demand = answers_from_demand

    def reset(self, instance, seed):
        self.inner.reset(instance, seed)

    def pick(self, epoch, demand):
        self.asked += 1
        return self.inner.pick(epoch, demand)


def test_a_tote_chooser_that_answers_from_the_demand_is_asked_once_per_demand(tmp_path):
    """The pipeline keeps such a chooser's answer while the demand stays (its SKU's stored
    totes, no spare tote of it anywhere): the same trace, from far fewer questions."""
    traces, asked = [], []
    for flag in (False, True):
        tote = CountingTote(flag)
        policy = compose("counted", params=CSGHParams(), choosers={"tote": tote})
        sim = Simulation(generate("L-3", "hai", 0), policy, trace=True)
        sim.run()
        sim.write_trace(tmp_path / "t.jsonl")
        traces.append((tmp_path / "t.jsonl").read_text().splitlines()[1:])
        asked.append(tote.asked)
    assert traces[0] == traces[1]
    assert asked[1] < asked[0] / 3, asked


class ChangingTote(CountingTote):
    """Claims to answer from the demand alone, but answers none to every other question."""

    def pick(self, epoch, demand):
        self.asked += 1
        return None if self.asked % 2 else self.inner.pick(epoch, demand)


def test_a_kept_answer_the_chooser_would_not_give_now_is_caught(monkeypatch):
    monkeypatch.setenv(CHECK_ENV, "1")
    policy = compose("changing", params=CSGHParams(), choosers={"tote": ChangingTote(True)})
    with pytest.raises(StaleView, match="chosen afresh"):
        Simulation(generate("S-3", "hai", 0), policy).run()
