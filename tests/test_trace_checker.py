"""Tests of the independent trace checker on tiny hand-built traces.

One valid trace (retrieve T1 to S1, pick 2 units for O1, order done, return T1 home) and,
for every rule, a small mutation of it that must fail with that rule.
"""

import copy
import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
from trace_checker import TraceViolation, check_trace

# Robot R1 and station S1 stand at (0, 0); tote T1 is stored at loc [2, 1, 1], whose
# floor point is (2, 1): 3 m away, 3 s of travel. Handling there takes 2 + 2*1*0.5/0.5 = 4 s,
# at the station 2 s; a pick of 2 units at least 2 s.
INSTANCE = {
    "format": "olsf-instance/1",
    "name": "tiny",
    "system": "hai",
    "seed": 0,
    "layout": {
        "bays": 4,
        "aisles": 2,
        "levels": 2,
        "pitch_m": 1.0,
        "level_height_m": 0.5,
        "stations": [{"id": "S1", "x_m": 0.0, "y_m": 0.0, "slots": 1, "buffer": 1}],
    },
    "robot_model": {"capacity": 2, "v_floor_mps": 1.0, "v_vertical_mps": 0.5, "t_handle_s": 2.0},
    "station_model": {"t_present_s": 1.0, "t_pick_unit_s": 1.0},
    "robots": [{"id": "R1", "x_m": 0.0, "y_m": 0.0}],
    "skus": [{"id": "A"}, {"id": "B"}],
    "totes": [{"id": "T1", "sku": "A", "qty": 5, "loc": [2, 1, 1]}],
    "orders": [{"id": "O1", "arrival_s": 0.0, "priority": 0, "lines": [{"sku": "A", "qty": 2}]}],
}
SUMMARY = {
    "type": "summary",
    "z_final": 2,
    "retrievals": 1,
    "returns": 1,
    "transfers": 0,
    "lb_z": 2,
    "makespan_s": 15.0,
}

# Indices into valid_events(); line number in the trace = index + 2.
OPEN, GO, LOAD, BACK, UNLOAD, PICK, DONE, TAKE, GO_HOME, STORE = range(10)


def travel(t0, t1, src, dst, robot="R1"):
    return {"type": "travel", "robot": robot, "t_start": t0, "t_end": t1, "from": src, "to": dst}


def handle(kind, t0, t1, tote="T1", robot="R1", **place):
    return {"type": kind, "robot": robot, "tote": tote, "t_start": t0, "t_end": t1, **place}


def pick(t0, t1, qty=2, tote="T1", order="O1", sku="A", station="S1"):
    return {
        "type": "pick",
        "station": station,
        "tote": tote,
        "order": order,
        "sku": sku,
        "qty": qty,
        "t_start": t0,
        "t_end": t1,
    }


def order_event(kind, t, order="O1", station="S1"):
    return {"type": kind, "t": t, "order": order, "station": station}


def valid_events():
    return [
        order_event("order_open", 0.0),
        travel(0.0, 3.0, [0.0, 0.0], [2.0, 1.0]),
        handle("load", 3.0, 7.0, loc=[2, 1, 1]),
        travel(7.0, 10.0, [2.0, 1.0], [0.0, 0.0]),
        handle("unload", 10.0, 12.0, station="S1"),
        pick(12.0, 15.0),
        order_event("order_done", 15.0),
        handle("load", 15.0, 17.0, station="S1"),
        travel(17.0, 20.0, [0.0, 0.0], [2.0, 1.0]),
        handle("unload", 20.0, 24.0, loc=[2, 1, 1]),
    ]


def trace_lines(instance, events, summary=SUMMARY, fmt="olsf-trace/1"):
    header = {"format": fmt, "instance": instance, "policy": "hand", "seed": 0}
    lines = [json.dumps(header)] + [json.dumps(e) for e in events]
    return lines + ([json.dumps(summary)] if summary is not None else [])


def by_start(events):
    return sorted(events, key=lambda e: e.get("t", e.get("t_start")))


def assert_rule(rule, instance, events, summary=SUMMARY):
    with pytest.raises(TraceViolation) as info:
        check_trace(trace_lines(instance, events, summary))
    assert info.value.rule == rule, str(info.value)
    return info.value


@pytest.fixture
def instance():
    return copy.deepcopy(INSTANCE)


@pytest.fixture
def events():
    return valid_events()


def add_tote(instance, tote_id, loc, sku="A", qty=5):
    instance["totes"].append({"id": tote_id, "sku": sku, "qty": qty, "loc": loc})


def add_station_s2(instance):
    instance["layout"]["stations"].append({"id": "S2", "x_m": 4.0, "y_m": 0.0, "slots": 1, "buffer": 1})


# -- valid traces ---------------------------------------------------------------------
def test_valid_trace_passes(instance, events):
    counts = check_trace(trace_lines(instance, events))
    assert counts == {"z_final": 2, "retrievals": 1, "returns": 1, "transfers": 0, "orders_done": 1}


def test_valid_trace_from_file(tmp_path, instance, events):
    path = tmp_path / "run.jsonl"
    path.write_text("\n".join(trace_lines(instance, events)) + "\n")
    assert check_trace(path)["z_final"] == 2
    assert check_trace(str(path))["z_final"] == 2


def test_transfer_is_counted(instance, events):
    add_station_s2(instance)
    moved = events[: TAKE + 1] + [
        travel(17.0, 21.0, [0.0, 0.0], [4.0, 0.0]),
        handle("unload", 21.0, 23.0, station="S2"),
        handle("load", 23.0, 25.0, station="S2"),
        travel(25.0, 28.0, [4.0, 0.0], [2.0, 1.0]),
        handle("unload", 28.0, 32.0, loc=[2, 1, 1]),
    ]
    summary = {**SUMMARY, "z_final": 3, "transfers": 1}
    counts = check_trace(trace_lines(instance, moved, summary))
    assert counts == {"z_final": 3, "retrievals": 1, "returns": 1, "transfers": 1, "orders_done": 1}


# -- format and ordering --------------------------------------------------------------
def test_wrong_format_string(instance, events):
    with pytest.raises(TraceViolation) as info:
        check_trace(trace_lines(instance, events, fmt="olsf-trace/2"))
    assert info.value.rule == "format"


def test_wrong_instance_format(instance, events):
    instance["format"] = "olsf-instance/9"
    assert_rule("format", instance, events)


def test_not_json_line(instance, events):
    lines = trace_lines(instance, events)
    lines[3] = "{not json"
    with pytest.raises(TraceViolation) as info:
        check_trace(lines)
    assert info.value.rule == "format"


def test_unknown_event_type(instance, events):
    events.insert(1, {"type": "teleport", "t": 0.0})
    assert_rule("format", instance, events)


def test_unsorted_lines(instance, events):
    events.insert(LOAD, events.pop(OPEN))  # order_open at t=0 just after the load at t=3
    violation = assert_rule("sorted", instance, events)
    assert str(violation).startswith(f"line {LOAD + 2}: rule sorted")


# -- robots ---------------------------------------------------------------------------
def test_travel_from_wrong_point(instance, events):
    events[GO]["from"] = [1.0, 0.0]
    assert_rule("robot_position", instance, events)


def test_load_away_from_its_floor_point(instance, events):
    events[LOAD]["loc"] = [3, 1, 1]
    assert_rule("robot_position", instance, events)


def test_robot_actions_overlap(instance, events):
    events[LOAD]["t_start"] = 2.5
    assert_rule("robot_overlap", instance, events)


def test_travel_too_fast(instance, events):
    events[GO]["t_end"] = 2.0
    assert_rule("travel_time", instance, events)


def test_storage_handling_too_fast(instance, events):
    events[LOAD]["t_end"] = 6.0  # level 1 needs 2 + 2 s
    assert_rule("handle_time", instance, events)


def test_station_handling_too_fast(instance, events):
    events[UNLOAD]["t_end"] = 11.0
    assert_rule("handle_time", instance, events)


# -- totes ----------------------------------------------------------------------------
def test_capacity_exceeded(instance, events):
    instance["robot_model"]["capacity"] = 1
    add_tote(instance, "T2", [2, 1, 0])
    assert_rule("capacity", instance, events[: LOAD + 1] + [handle("load", 7.0, 9.0, tote="T2", loc=[2, 1, 0])])


def test_load_where_the_tote_is_not(instance, events):
    events[LOAD]["loc"] = [2, 1, 0]  # same floor point, other level
    assert_rule("tote_location", instance, events)


def test_unload_of_tote_not_aboard(instance, events):
    del events[LOAD]
    assert_rule("tote_location", instance, events)


def test_load_at_station_of_tote_not_there(instance, events):
    assert_rule("tote_location", instance, events[: BACK + 1] + [handle("load", 10.0, 12.0, station="S1")])


def test_load_before_unload_ends(instance, events):
    instance["robots"].append({"id": "R2", "x_m": 0.0, "y_m": 0.0})
    late = handle("load", 11.0, 13.0, robot="R2", station="S1")
    assert_rule("tote_location", instance, events[: UNLOAD + 1] + [late])


def test_return_to_occupied_location(instance, events):
    add_tote(instance, "T2", [2, 1, 0])
    events[STORE]["loc"] = [2, 1, 0]
    assert_rule("location_occupied", instance, events)


def test_instance_totes_share_a_location(instance, events):
    add_tote(instance, "T2", [2, 1, 1])
    assert_rule("location_occupied", instance, events)


@pytest.mark.parametrize(
    "index, field, value", [(GO, "robot", "R9"), (LOAD, "tote", "T9"), (OPEN, "order", "O9"), (OPEN, "station", "S9")]
)
def test_unknown_ids(instance, events, index, field, value):
    events[index][field] = value
    violation = assert_rule("unknown_id", instance, events)
    assert value in str(violation)


def test_station_buffer_exceeded(instance, events):
    instance["layout"]["stations"][0]["buffer"] = 0
    violation = assert_rule("station_buffer", instance, events)
    assert str(violation).startswith(f"line {UNLOAD + 2}: rule station_buffer: station S1")


# -- orders and picks -----------------------------------------------------------------
def test_slots_exceeded(instance, events):
    instance["orders"].append({"id": "O2", "arrival_s": 0.0, "priority": 0, "lines": [{"sku": "A", "qty": 1}]})
    events.insert(OPEN + 1, order_event("order_open", 0.0, order="O2"))
    assert_rule("slots", instance, events)


def test_order_opened_twice(instance, events):
    events.insert(OPEN + 1, order_event("order_open", 0.0))
    assert_rule("order_open", instance, events)


def test_order_opened_before_arrival(instance, events):
    instance["orders"][0]["arrival_s"] = 1.0
    assert_rule("order_open", instance, events)


def test_pick_before_unload_ends(instance, events):
    events[PICK] = pick(11.5, 14.5)
    assert_rule("pick", instance, events)


def test_pick_for_order_not_open(instance, events):
    del events[OPEN]
    assert_rule("pick", instance, events)


def test_pick_wrong_sku(instance, events):
    events[PICK]["sku"] = "B"
    assert_rule("pick", instance, events)


def test_pick_more_than_demand(instance, events):
    events[PICK]["qty"] = 3
    assert_rule("pick", instance, events)


def test_pick_more_than_tote_holds(instance, events):
    instance["totes"][0]["qty"] = 1
    assert_rule("pick", instance, events)


def test_pick_zero_units(instance, events):
    events[PICK]["qty"] = 0
    assert_rule("pick", instance, events)


def test_tote_loaded_away_during_pick(instance, events):
    events[TAKE].update(t_start=14.0, t_end=16.0)
    assert_rule("pick", instance, by_start(events))


def test_picks_overlap(instance, events):
    events[PICK : PICK + 1] = [pick(12.0, 14.0, qty=1), pick(13.0, 15.0, qty=1)]
    assert_rule("picker_overlap", instance, events)


def test_pick_too_fast(instance, events):
    events[PICK]["t_end"] = 13.0
    assert_rule("pick_time", instance, events)


def test_order_done_with_demand_left(instance, events):
    events[PICK]["qty"] = 1
    assert_rule("order_done", instance, events)


def test_order_done_before_last_pick_ends(instance, events):
    events[DONE]["t"] = 14.0
    assert_rule("order_done", instance, events)


def test_order_done_twice(instance, events):
    events.insert(DONE + 1, order_event("order_done", 15.0))
    assert_rule("order_done", instance, events)


def test_order_done_at_other_station(instance, events):
    add_station_s2(instance)
    events[DONE]["station"] = "S2"
    assert_rule("order_done", instance, events)


# -- end state, journeys, summary -----------------------------------------------------
def test_order_never_done(instance, events):
    del events[DONE]
    assert_rule("end_state", instance, events)


def test_tote_left_at_station(instance, events):
    assert_rule("end_state", instance, events[:TAKE])


def test_storage_to_storage_journey(instance, events):
    moved = events[: LOAD + 1] + [handle("unload", 7.0, 11.0, loc=[2, 1, 1])]
    assert_rule("journey_kind", instance, moved)


def test_station_to_same_station_journey(instance, events):
    moved = events[: TAKE + 1] + [handle("unload", 17.0, 19.0, station="S1")]
    assert_rule("journey_kind", instance, moved)


@pytest.mark.parametrize("key, value", [("z_final", 3), ("retrievals", 2), ("transfers", 1), ("lb_z", 4)])
def test_summary_mismatch(instance, events, key, value):
    assert_rule("summary", instance, events, {**SUMMARY, key: value})


def test_summary_missing_field(instance, events):
    summary = dict(SUMMARY)
    del summary["lb_z"]
    assert_rule("summary", instance, events, summary)


def test_summary_line_missing(instance, events):
    assert_rule("summary", instance, events, summary=None)


def test_event_after_summary(instance, events):
    lines = trace_lines(instance, events) + [json.dumps(order_event("order_open", 30.0))]
    with pytest.raises(TraceViolation) as info:
        check_trace(lines)
    assert info.value.rule == "format"
