"""The epoch pipeline: policies assembled from stage choosers, each part pluggable."""

import pytest
from trace_checker import check_trace

from olsf.policies.compose import compose, csgh
from olsf.policies.csgh import CSGHTote
from olsf.policies.csgh_params import CSGHParams
from olsf.policies.pipeline import Demand, EpochPipeline
from olsf.policies.registry import make_policy
from olsf.simulator.instances import generate
from olsf.simulator.policy_protocol import Cancellable, Policy, StageTimed
from olsf.simulator.simulation import Simulation


class NeverHold:
    def reset(self, instance, seed):
        pass

    def hold(self, epoch, station, tote):
        return False


class RecordingTote:
    """C-SGH's tote chooser, composed, with every demand it was asked about."""

    def __init__(self, params):
        self.inner = CSGHTote(params)
        self.demands: list[Demand] = []

    def reset(self, instance, seed):
        self.inner.reset(instance, seed)

    def pick(self, epoch, demand):
        self.demands.append(demand)
        return self.inner.pick(epoch, demand)


def assembled(**parts) -> EpochPipeline:
    return compose("assembled", params=CSGHParams(), choosers=parts)


def run(policy, name="L-2", system="hai", seed=0):
    sim = Simulation(generate(name, system, seed), policy, seed=seed, trace=True)
    return sim.run(), sim


def trace(sim, path) -> list[str]:
    sim.write_trace(path)
    return path.read_text().splitlines()


def test_csgh_from_its_parts_is_csgh(tmp_path):
    """The registry's csgh-v1 and a pipeline assembled from the C-SGH choosers decide alike."""
    a, sim_a = run(make_policy("csgh-v1"))
    b, sim_b = run(assembled())
    assert a.z_final == b.z_final and a.makespan_s == b.makespan_s
    assert trace(sim_a, tmp_path / "a.jsonl")[1:] == trace(sim_b, tmp_path / "b.jsonl")[1:]  # all but the header


@pytest.mark.parametrize("system", ["hai", "exotec"])
def test_a_swapped_hold_chooser_takes_effect_and_stays_feasible(system, tmp_path):
    _, base = run(assembled(), system=system)
    never, sim = run(assembled(hold=NeverHold()), system=system)
    # the chooser was used: the decisions differ (the traces hold no wall-clock time; the
    # summaries do, so comparing those would hold even with the swap undone)
    assert trace(sim, tmp_path / "t.jsonl")[1:] != trace(base, tmp_path / "base.jsonl")[1:]
    figures = check_trace(trace(sim, tmp_path / "t.jsonl"))
    assert figures["z_final"] == never.z_final


def test_the_tote_chooser_sees_untaken_candidates_only():
    tote = RecordingTote(CSGHParams())
    run(assembled(tote=tote), name="S-3")
    assert tote.demands
    for d in tote.demands:
        assert d.gap > 0 and d.sku
        assert all(t.sku == d.sku for t in d.transfers)
        assert len(set(d.stored)) == len(d.stored)


def test_the_pipeline_declares_what_the_service_asks_for():
    policy = csgh()
    assert isinstance(policy, Policy) and isinstance(policy, Cancellable) and isinstance(policy, StageTimed)
    policy.reset(generate("S-1", "hai", 0), 0)
    policy.cancel()  # no learned chooser: nothing to stop, and no error
    run(policy, name="S-1")
    assert policy.last_timing == {}  # only learned heads report stage time


def test_cancel_reaches_a_cancellable_chooser():
    class Stoppable:
        cancelled = 0

        def reset(self, instance, seed):
            pass

        def cancel(self):
            Stoppable.cancelled += 1

    assembled(robot=Stoppable()).cancel()
    assert Stoppable.cancelled == 1


def test_a_bounded_tote_stage_serves_the_stations_with_most_room(tmp_path):
    """``tote_stations``: an epoch builds demands at no more stations than the bound, those
    with the most buffer room (ties in station order), and the shift still ends feasibly."""
    from olsf.policies.pipeline import neediest_stations

    class Checking(RecordingTote):
        def pick(self, epoch, demand):
            wanting = neediest_stations(epoch.draft, None)
            ranked = sorted(range(len(wanting)), key=lambda i: (-wanting[i][1], i))[:2]
            assert demand.station.id in {wanting[i][0].id for i in ranked}
            return super().pick(epoch, demand)

    tote = Checking(CSGHParams())
    policy = assembled(tote=tote)
    policy.tote_stations = 2
    bounded, sim = run(policy, name="L-2")  # 5 stations
    assert tote.demands and len({d.station.id for d in tote.demands}) > 2  # every station is served in turn
    assert check_trace(trace(sim, tmp_path / "t.jsonl"))["z_final"] == bounded.z_final
    _, unbounded = run(assembled())
    assert trace(sim, tmp_path / "t.jsonl")[1:] != trace(unbounded, tmp_path / "u.jsonl")[1:]  # the bound took effect


def test_a_forked_draft_is_built_on_apart():
    import copy

    from olsf.simulator.domain import STORAGE, Stop
    from olsf.simulator.draft import DecisionDraft

    sim = Simulation(generate("L-1", "hai", 2), None, seed=2)
    policy = make_policy("csgh", system="hai")
    policy.reset(sim.instance, 2)
    for epoch in range(1000):  # on to a state with totes at stations, two orders waiting and a free slot
        assert sim.next_epoch()
        state = sim.state
        draft = DecisionDraft(state)
        waiting = len(draft.pending_orders()) >= 2 and any(draft.free_slots(s) > 0 for s in state.stations.values())
        if epoch >= 10 and waiting and any(t.where == "station" for t in state.totes.values()):
            break
        sim.submit(policy.decide(state))
    station = next(s for s in state.stations.values() if draft.free_slots(s) > 0)
    order = draft.pending_orders()[0]
    draft.open(order.id, station.id)
    before = {k: copy.deepcopy(v) for k, v in vars(draft).items() if k != "state"}
    fork = draft.fork()
    assert vars(fork).keys() == vars(draft).keys() and fork.state is state
    assert fork.uncovered(station) == draft.uncovered(station) and fork.decision() == draft.decision()
    tote = next(t for t in state.totes.values() if t.where == "storage" and t.id not in draft.reserved)
    fork.move(tote.id, station.id)
    fork.open(draft.pending_orders()[1].id, station.id)
    robot = next(iter(state.robots))
    fork.plan(robot, [Stop("load", tote.id, tote.home), Stop("unload", tote.id, station.id)])
    fork.move(next(t for t in state.totes.values() if t.where == "station").id, STORAGE)
    assert {k: v for k, v in vars(draft).items() if k != "state"} == before  # the draft as it was
    assert fork.decision() != draft.decision()
