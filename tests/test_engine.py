import pytest

from olsf.policies.registry import HEURISTICS, make_policy
from olsf.simulator.engine import EPOCH, EVENT, Engine
from olsf.simulator.instances import generate
from olsf.simulator.simulation import Simulation


def test_events_run_by_time_then_priority_then_schedule_order():
    engine, seen = Engine(), []
    engine.schedule(2.0, seen.append, "late")
    engine.schedule(1.0, seen.append, "epoch", priority=EPOCH)
    engine.schedule(1.0, seen.append, "first")
    engine.schedule(1.0, seen.append, "second", priority=EVENT)
    engine.schedule(0.5, seen.append, "early")
    engine.run()
    assert seen == ["early", "first", "second", "epoch", "late"]
    assert engine.now == 2.0


def test_run_until_stops_before_later_events():
    engine, seen = Engine(), []
    for t in (1.0, 2.0, 3.0):
        engine.schedule(t, seen.append, t)
    engine.run(until=2.0)
    assert seen == [1.0, 2.0] and len(engine) == 1


def test_scheduling_in_the_past_is_refused():
    engine = Engine()
    engine.schedule(5.0, lambda: None)
    engine.step()
    with pytest.raises(ValueError, match="past"):
        engine.schedule(4.0, lambda: None)


@pytest.mark.parametrize("system", ["hai", "exotec"])
@pytest.mark.parametrize("policy", HEURISTICS)
def test_same_seed_gives_the_same_trace_bytes(tmp_path, system, policy):
    paths = []
    for k in range(2):
        sim = Simulation(generate("L-1", system, 7), make_policy(policy), seed=7, trace=True)
        sim.run()
        paths.append(tmp_path / f"{k}.jsonl")
        sim.write_trace(paths[-1])
    assert paths[0].read_bytes() == paths[1].read_bytes()
    other = Simulation(generate("L-1", system, 8), make_policy(policy), seed=8, trace=True)
    other.run()
    other.write_trace(tmp_path / "other.jsonl")
    assert (tmp_path / "other.jsonl").read_bytes() != paths[0].read_bytes()
