"""The feature-and-mask module: masks, merging, the top-k bound, and replay of the experts.

Replaying an expert's actions through a stage subproblem must rebuild the expert's own
solution (same objective): that is what makes the subproblem a faithful remaining
problem for the heads to learn on.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from olsf.features import NO_ACTION
from olsf.features.order import CLOSE, OrderSubproblem, expert_in_pairs
from olsf.features.robot import RobotSubproblem, expert_in_time_order
from olsf.features.spec import STAGE_FEATURES, subproblem_of
from olsf.features.tote import ToteSubproblem
from olsf.stages.problems import RobotTask, check_order, check_tote, evaluate_order, evaluate_robot, evaluate_tote
from olsf.stages.spec import STATIC_STAGE_NAMES
from olsf.training.expert import input_from_json, read_records
from olsf.training.imitation.replay import Samples, replay_record

SYSTEMS = ("hai", "exotec")
STAGES = STATIC_STAGE_NAMES


def records(system: str, stage: str, n: int = 12) -> list[dict]:
    return list(itertools.islice(read_records(f"data/expert/{system}/{stage}/val.jsonl.gz"), n))


@pytest.mark.parametrize("system", SYSTEMS)
@pytest.mark.parametrize("stage", STAGES)
def test_expert_replay_rebuilds_the_expert_solution(system, stage):
    for rec in records(system, stage):
        inp = input_from_json(stage, rec["input"])
        sub = subproblem_of(stage).from_input(inp)
        steps = rec["steps"]
        if stage == "robot":
            steps = [[k, [k]] for k in expert_in_time_order(sub, steps)]
        elif stage == "order":
            steps = expert_in_pairs(sub, steps)
        for action, _ in steps:
            obs = sub.observe()
            assert obs.keys[0] == NO_ACTION and obs.mask.any()
            if stage == "tote":
                sub.apply(action[0], action[1])
            else:
                sub.apply(action if action == "END" else tuple(action))
        assert sub.done
        if stage == "order":
            assignment = sub.assignment()
            check_order(inp, assignment)
            assert evaluate_order(inp, assignment) == rec["objective"]
        elif stage == "tote":
            check_tote(inp, sub.uses)
            assert evaluate_tote(inp, sub.uses)[0] == rec["objective"]
        else:
            assert evaluate_robot(inp, sub.routes) == pytest.approx(rec["objective"], abs=1e-3)


@pytest.mark.parametrize("system", SYSTEMS)
@pytest.mark.parametrize("stage", STAGES)
def test_observations_are_well_formed(system, stage):
    out = Samples()
    for rec in records(system, stage, 6):
        replay_record(stage, rec, 8, out)
    assert len(out) > 0
    for cont, kind, mask, target in zip(out.cont, out.kind, out.mask, out.target):
        assert cont.shape == (len(kind), STAGE_FEATURES[stage].n_features) and cont.dtype == np.float32
        assert np.isfinite(cont).all()
        assert kind[0] == 0 and (kind[1:] > 0).all()
        assert mask.any() and mask.sum() >= 2  # samples are the steps with a real choice
        assert target.any() and not (target & ~mask).any()  # expert actions are always valid
        if stage != "robot":  # the top-k bound (robot drops and order closes come on top of it)
            assert (kind == 1).sum() <= 8


def test_identical_orders_and_stations_merge_into_one_candidate_with_a_count():
    orders = [("O1", frozenset("AB")), ("O2", frozenset("AB")), ("O3", frozenset("C")), ("O4", frozenset("AB"))]
    obs = OrderSubproblem(orders, [("W1", [2, 2]), ("W2", [2, 2])]).observe()
    assert set(obs.keys) == {NO_ACTION, ("O1", "W1"), ("O3", "W1")}  # W2 is in W1's state: one class
    row = obs.index(("O1", "W1"))
    assert obs.cont[row, 4] == pytest.approx(math.log1p(3)) and obs.cont[row, 13] == pytest.approx(math.log1p(2))


def test_pairs_rank_each_station_by_the_new_skus_the_order_brings_there():
    orders = [("O1", frozenset("AB")), ("O2", frozenset("C"))]
    sub = OrderSubproblem(orders, [("W1", [2]), ("W2", [2])], bin_skus={"W2": {"A", "B"}}, close_allowed=False)
    obs = sub.observe(k=2)
    assert obs.keys == (NO_ACTION, ("O1", "W2"), ("O2", "W1")) and obs.cut == 2
    assert obs.cont[1, 1] == 0 and obs.cont[1, 8] == 0  # O1 adds nothing at W2, its best station
    sub.apply(("O1", "W2"))
    assert sub.bin_skus["W2"] == {"A", "B"} and sub.slots_at("W2") == 1 and sub.placed == {"O1": ("W2", 0)}


def test_close_is_masked_when_the_rest_would_not_fit_and_a_full_bin_moves_on():
    orders = [(f"O{i}", frozenset({f"S{i}"})) for i in range(4)]
    sub = OrderSubproblem(orders, [("W1", [2, 2])])
    sub.apply(("O0", "W1"))
    obs = sub.observe()
    assert not obs.mask[obs.index((CLOSE, "W1"))]  # 3 orders left, 2 slots after this bin
    sub.apply(("O1", "W1"))
    assert sub.bin["W1"] == 1 and sub.slots_at("W1") == 2  # the full bin closed itself
    assert (CLOSE, "W1") not in sub.observe().keys  # an empty bin has nothing to close


def test_online_order_stage_never_closes_a_free_slot():
    sub = OrderSubproblem([("O1", frozenset("A"))], [("W1", [2])], filled={"W1": 1}, close_allowed=False)
    obs = sub.observe()
    assert obs.keys == (NO_ACTION, ("O1", "W1")) and obs.mask.tolist() == [False, True]


def test_expert_bins_map_onto_any_fresh_station_and_close_when_complete():
    orders = [("O1", frozenset("A")), ("O2", frozenset("B")), ("O3", frozenset("A"))]
    sub = OrderSubproblem(orders, [("W1", [2, 2]), ("W2", [2, 2])])
    plan = expert_in_pairs(sub, [["O1", ["O1", "O3"]], ["O3", ["O3"]], [CLOSE, [CLOSE]], ["O2", ["O2"]]])
    first_action, first_best = plan[0]
    assert first_action == ("O1", "W1") and set(first_best) >= {("O1", "W2"), ("O2", "W1"), ("O3", "W2")}
    for action, _ in plan:
        sub.apply(action)
    groups = {}
    for oid, b in sub.assignment().items():
        groups.setdefault(b, set()).add(oid)
    assert sorted(map(sorted, groups.values())) == [["O1", "O3"], ["O2"]]


def test_tote_candidates_merge_equal_totes_and_skip_is_valid_only_without_stock():
    totes = {"T1": ("A", 5), "T2": ("A", 5), "T3": ("A", 2), "T4": ("B", 9)}
    trip = {t: {"W0": 30.0} for t in totes}
    sub = ToteSubproblem([(("W0", 0), "W0", "A", 4)], totes, trip)
    obs = sub.observe()
    assert set(obs.keys) == {NO_ACTION, "T1", "T3"} and not obs.mask[0]
    sub.apply("T1")
    assert sub.done and sub.uses == [(("W0", 0), "T1", 4)]
    empty = ToteSubproblem([(("W0", 0), "W0", "C", 1)], totes, trip)
    assert empty.observe().mask.tolist() == [True]


def test_robot_stage_moves_the_earliest_robot_and_the_last_one_cannot_quit():
    tasks = [RobotTask("T1", (0.0, 0.0), 5.0, (10.0, 0.0), 5.0), RobotTask("T2", (20.0, 0.0), 5.0, (10.0, 0.0), 5.0)]
    sub = RobotSubproblem(tasks, [("R0", (0.0, 0.0)), ("R1", (20.0, 0.0))], capacity=1, v_floor_mps=1.0)
    assert sub.current.id == "R0"
    sub.apply(("P", 0))
    assert sub.current.id == "R1"  # R0's clock moved on
    sub.apply("END")
    obs = sub.observe()
    assert not obs.mask[0]  # R0 is the last working robot and still holds a tote
    sub.apply(("D", 0))
    assert not sub.observe().mask[0]  # T2 is left: the last robot must take it
    for key in (("P", 1), ("D", 1)):
        sub.apply(key)
    assert sub.done and sub.routes == {"R0": [("P", 0), ("D", 0), ("P", 1), ("D", 1)], "R1": []}


def test_clones_do_not_share_state():
    for stage in STAGES:
        rec = records("hai", stage, 1)[0]
        sub = subproblem_of(stage).from_input(input_from_json(stage, rec["input"]))
        twin = sub.clone()
        obs = twin.observe()
        twin.apply(obs.keys[int(np.flatnonzero(obs.mask)[-1])])
        assert sub.observe().keys == obs.keys


def test_transfers_are_a_second_kind_and_alone_they_may_be_skipped():
    totes = {"T1": ("A", 5), "X1": ("A", 2)}
    trip = {"T1": {"W0": 40.0}, "X1": {"W0": 12.0}}
    sub = ToteSubproblem([("W0", "W0", "A", 4)], totes, trip, transfers=frozenset({"X1"}))
    obs = sub.observe()
    assert obs.kind[obs.index("X1")] == 2 and obs.kind[obs.index("T1")] == 1
    assert not obs.mask[0]  # a stored tote can serve: no skipping
    only_transfer = ToteSubproblem(
        [("W0", "W0", "A", 4)], {"X1": ("A", 2)}, {"X1": {"W0": 12.0}}, transfers=frozenset({"X1"})
    )
    assert only_transfer.observe().mask.tolist() == [True, True]


def test_hold_is_masked_without_a_free_buffer_place():
    from olsf.features.hold import HOLD, RETURN, HoldSubproblem

    def sub(room: int, units: int = 3) -> HoldSubproblem:
        return HoldSubproblem(units, 1, 4, 0.2, room, 6, False, 0, 10)

    obs = sub(2).observe()
    assert obs.keys == ("NO_ACTION", HOLD, RETURN) and obs.mask.tolist() == [False, True, True]
    assert sub(0).observe().mask.tolist() == [False, False, True]
    assert sub(2, units=0).observe().mask.tolist() == [False, False, True]  # an empty tote goes home
    assert obs.kind.tolist() == [0, 1, 2] and (obs.cont[1] == obs.cont[2]).all()
    done = HoldSubproblem(3, 0, 0, 0.2, 4, 6, True, 0, 0)  # every order arrived, none needs the SKU
    assert done.observe().mask.tolist() == [False, False, True]  # held, it would wait for good


def test_hold_inputs_name_every_field_the_observation_reads():
    """A head remembers hold answers on ``inputs()``: every field but the choice must be in it."""
    from dataclasses import fields, replace

    from olsf.features.hold import HoldSubproblem

    base = HoldSubproblem(3, 1, 4, 0.2, 2, 6, False, 5, 10)
    for f in fields(HoldSubproblem):
        if f.name == "choice":
            continue
        value = getattr(base, f.name)
        other = replace(base, **{f.name: (not value) if isinstance(value, bool) else value + 1})
        assert other.inputs() != base.inputs(), f.name
