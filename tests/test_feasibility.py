"""Every feasibility rule, by name, on the tiny instance at its first decision epoch."""

import pytest
from conftest import tiny_instance

from olsf.simulator.domain import STORAGE, Decision, OrderOpen, RobotPlan, Stop, ToteMove
from olsf.simulator.feasibility import InfeasibleDecision
from olsf.simulator.simulation import Simulation

HOME = {"T0": (0, 0, 0), "T1": (1, 0, 2), "T2": (2, 1, 1), "T4": (0, 1, 2)}


def at_first_epoch(**kw) -> Simulation:
    sim = Simulation(tiny_instance(**kw), None)
    assert sim.next_epoch()
    return sim


def retrieve(tote, station, robot="R0"):
    return Decision(
        tote_moves=(ToteMove(tote, station),),
        robot_plans=(RobotPlan(robot, (Stop("load", tote, HOME[tote]), Stop("unload", tote, station))),),
    )


def snapshot(sim):
    s = sim.state
    return (
        list(s.pending),
        dict(s.unassigned),
        list(s.idle_robots),
        [(t.move, t.robot) for t in s.totes.values()],
        [list(st.open_orders) for st in s.stations.values()],
        [set(st.inbound) for st in s.stations.values()],
    )


CASES = {
    "order_unknown": Decision(open_orders=(OrderOpen("nope", "W0"),)),
    "order_twice": Decision(open_orders=(OrderOpen("O0", "W0"), OrderOpen("O0", "W1"))),
    "station_unknown": Decision(open_orders=(OrderOpen("O0", "W9"),)),
    "station_slots": Decision(open_orders=(OrderOpen("O0", "W0"), OrderOpen("O1", "W0"), OrderOpen("O2", "W0"))),
    "tote_unknown": Decision(tote_moves=(ToteMove("T99", "W0"),)),
    "tote_twice": Decision(tote_moves=(ToteMove("T0", "W0"), ToteMove("T0", "W1"))),
    "move_dest": Decision(tote_moves=(ToteMove("T0", STORAGE),)),
    "station_buffer": Decision(tote_moves=tuple(ToteMove(t, "W0") for t in ("T0", "T1", "T2", "T3", "T4"))),
    "robot_unknown": Decision(robot_plans=(RobotPlan("R9", ()),)),
    "plan_empty": Decision(robot_plans=(RobotPlan("R0", ()),)),
    "stop_task": Decision(robot_plans=(RobotPlan("R0", (Stop("load", "T0", (0, 0, 0)), Stop("unload", "T0", "W0"))),)),
    "stop_place": Decision(
        tote_moves=(ToteMove("T0", "W0"),),
        robot_plans=(RobotPlan("R0", (Stop("load", "T0", (1, 0, 0)), Stop("unload", "T0", "W0"))),),
    ),
    "stop_sequence": Decision(
        tote_moves=(ToteMove("T0", "W0"),),
        robot_plans=(RobotPlan("R0", (Stop("unload", "T0", "W0"), Stop("load", "T0", (0, 0, 0)))),),
    ),
}


@pytest.mark.parametrize("rule", sorted(CASES))
def test_rule_is_named_and_nothing_changes(rule):
    sim = at_first_epoch()
    before = snapshot(sim)
    with pytest.raises(InfeasibleDecision) as err:
        sim.submit(CASES[rule])
    assert err.value.rule == rule
    assert rule in str(err.value)
    assert snapshot(sim) == before


def test_order_not_pending_once_opened():
    sim = at_first_epoch()
    sim.submit(Decision(open_orders=(OrderOpen("O0", "W0"),)))
    with pytest.raises(InfeasibleDecision, match="order_not_pending"):
        sim.submit(Decision(open_orders=(OrderOpen("O0", "W1"),)))


def test_tote_reserved_by_an_earlier_move():
    sim = at_first_epoch()
    sim.submit(Decision(tote_moves=(ToteMove("T0", "W0"),)))
    with pytest.raises(InfeasibleDecision) as err:
        sim.submit(Decision(tote_moves=(ToteMove("T0", "W1"),)))
    assert err.value.rule == "tote_reserved"


def test_robot_twice_and_robot_busy():
    sim = at_first_epoch()
    two = retrieve("T0", "W0")
    twice = Decision(
        tote_moves=two.tote_moves + (ToteMove("T2", "W1"),),
        robot_plans=two.robot_plans + retrieve("T2", "W1").robot_plans,
    )
    with pytest.raises(InfeasibleDecision) as err:
        sim.submit(twice)
    assert err.value.rule == "robot_twice"
    sim.submit(retrieve("T0", "W0"))
    with pytest.raises(InfeasibleDecision) as err:
        sim.submit(retrieve("T2", "W1"))
    assert err.value.rule == "robot_busy"


def test_unload_at_the_wrong_destination_is_stop_place():
    sim = at_first_epoch()
    bad = Decision(
        tote_moves=(ToteMove("T0", "W0"),),
        robot_plans=(RobotPlan("R0", (Stop("load", "T0", (0, 0, 0)), Stop("unload", "T0", "W1"))),),
    )
    with pytest.raises(InfeasibleDecision) as err:
        sim.submit(bad)
    assert err.value.rule == "stop_place"


def test_a_plan_that_ends_with_a_tote_on_board_is_stop_sequence():
    sim = at_first_epoch()
    bad = Decision(tote_moves=(ToteMove("T0", "W0"),), robot_plans=(RobotPlan("R0", (Stop("load", "T0", (0, 0, 0)),)),))
    with pytest.raises(InfeasibleDecision, match="on board"):
        sim.submit(bad)


def test_robot_capacity_counts_totes_on_board():
    sim = at_first_epoch(system="exotec")  # capacity 1
    stops = (
        Stop("load", "T0", (0, 0, 0)),
        Stop("load", "T2", (2, 1, 1)),
        Stop("unload", "T0", "W0"),
        Stop("unload", "T2", "W0"),
    )
    bad = Decision(tote_moves=(ToteMove("T0", "W0"), ToteMove("T2", "W0")), robot_plans=(RobotPlan("R0", stops),))
    with pytest.raises(InfeasibleDecision) as err:
        sim.submit(bad)
    assert err.value.rule == "robot_capacity"
    sequential = (
        Stop("load", "T0", (0, 0, 0)),
        Stop("unload", "T0", "W0"),
        Stop("load", "T2", (2, 1, 1)),
        Stop("unload", "T2", "W0"),
    )
    sim.submit(Decision(tote_moves=bad.tote_moves, robot_plans=(RobotPlan("R0", sequential),)))


def test_transfer_to_the_station_the_tote_is_at_is_move_dest():
    sim = at_first_epoch()
    sim.submit(retrieve("T0", "W0"))
    while "T0" not in sim.state.stations["W0"].present:
        assert sim.next_epoch()
    with pytest.raises(InfeasibleDecision) as err:
        sim.submit(Decision(tote_moves=(ToteMove("T0", "W0"),)))
    assert err.value.rule == "move_dest"
    sim.submit(Decision(tote_moves=(ToteMove("T0", STORAGE),)))
    assert sim.state.unassigned["T0"].dest == STORAGE
