"""The dynamics on the tiny instance, timed by hand from docs/problem.md sections 2 and 3."""

import pytest
from conftest import tiny_instance

from olsf.simulator.domain import STORAGE, Decision, OrderOpen, RobotPlan, Stop, ToteMove
from olsf.simulator.metrics import lb_z
from olsf.simulator.simulation import Simulation


def open_o0_and_bring_t0() -> Decision:
    """Open O0 at W0 and have R0 bring T0 (A, 5 units, level 0) there."""
    return Decision(
        open_orders=(OrderOpen("O0", "W0"),),
        tote_moves=(ToteMove("T0", "W0"),),
        robot_plans=(RobotPlan("R0", (Stop("load", "T0", (0, 0, 0)), Stop("unload", "T0", "W0"))),),
    )


def test_lb_z_by_hand():
    # A: 3 units, fullest tote 5 -> 1 tote; B: 3 units, a 4 -> 1; C: 3 units, a 6 -> 1.
    assert lb_z(tiny_instance()) == 2 * 3


def test_one_retrieval_pick_and_return_are_timed_as_the_contract_says():
    sim = Simulation(tiny_instance(orders=[[("A", 2)]]), None, trace=True)
    assert sim.next_epoch()
    sim.submit(open_o0_and_bring_t0())
    while "T0" not in [t for t in sim.state.stations["W0"].present if sim.state.totes[t].status == "idle"]:
        assert sim.next_epoch()
    sim.submit(
        Decision(
            tote_moves=(ToteMove("T0", STORAGE),),
            robot_plans=(RobotPlan("R0", (Stop("load", "T0", "W0"), Stop("unload", "T0", (0, 0, 0)))),),
        )
    )
    assert not sim.next_epoch()
    spans = [(e.type, e.start, getattr(e, "t_end", None)) for e in sim.recorder.events.in_order()]
    # hai: load at level 0 = 5 s; 3 m at 1.5 m/s = 2 s; unload at a station 5 s;
    # pick: 3 s presentation + 2 units x 2 s; then back the same way.
    assert spans == [
        ("order_open", 0.0, None),
        ("load", 0.0, 5.0),
        ("travel", 5.0, 7.0),
        ("unload", 7.0, 12.0),
        ("pick", 12.0, 19.0),
        ("order_done", 19.0, None),
        ("load", 19.0, 24.0),
        ("travel", 24.0, 26.0),
        ("unload", 26.0, 31.0),
    ]
    summary = sim.summary()
    assert (summary.z_final, summary.retrievals, summary.returns) == (2, 1, 1)
    assert summary.makespan_s == 19.0 and summary.end_s == 31.0
    assert summary.robot_travel_m == pytest.approx(6.0)
    assert sim.state.totes["T0"].qty == 3


def test_a_tote_at_the_station_serves_an_order_opened_later():
    sim = Simulation(tiny_instance(orders=[[("A", 1)], [("A", 2)]], arrivals=[0.0, 100.0]), None)
    assert sim.next_epoch()
    sim.submit(open_o0_and_bring_t0())
    while sim.state.now < 100.0:
        assert sim.next_epoch()
    sim.submit(Decision(open_orders=(OrderOpen("O1", "W0"),)))  # no new tote: T0 is still there
    while sim.state.orders["O1"].status != "done":
        assert sim.next_epoch()
    assert sim.state.orders["O1"].done_s == pytest.approx(100.0 + 3.0 + 2 * 2.0)
    assert sim.recorder.journeys["retrieval"] == 1 and sim.state.totes["T0"].qty == 2
