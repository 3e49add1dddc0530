"""The shift ends only when nothing decided is still under way.

An instance hypothesis found (tests/test_properties.py): g3 decides to fetch a tote for a
demand that is covered by the time a robot is free, and the robot starts for it after the
last order is done. The shift used to end there, with the tote reserved in storage, the
robot mid-load and its busy time running past the end (utilisation above 1). Now the shift
goes on until the fetched tote is back in storage, and those two moves count.
"""

from __future__ import annotations

from pathlib import Path

from trace_checker import check_trace

from olsf.policies.registry import make_policy
from olsf.simulator import instance_io
from olsf.simulator.simulation import Simulation

INSTANCE = Path(__file__).parent / "data" / "stale_fetch_at_shift_end.json"


def test_a_fetch_under_way_keeps_the_shift_going(tmp_path):
    sim = Simulation(instance_io.read(INSTANCE), make_policy("g3"), trace=True)
    summary = sim.run()
    state = sim.state
    assert all(o.status == "done" for o in state.orders.values())
    assert all(t.where == "storage" and t.move is None for t in state.totes.values())
    assert state.fetches_under_way == 0
    assert summary.robot_utilisation <= 1.0
    sim.write_trace(tmp_path / "t.jsonl")
    assert check_trace(tmp_path / "t.jsonl")["z_final"] == summary.z_final == 10  # the stale fetch and its return
