"""One trace schema (``simulator/trace.py``) for the simulator's trace and the service's live
view: a shift simulated with an in-process service deciding gives both traces of the same
decisions, and every event of each is one of the schema's kinds, read back as itself."""

from __future__ import annotations

import json
from collections import Counter

import pytest

from olsf.service import schemas
from olsf.service.live_view import LiveTrace
from olsf.service.remote import InProcessPolicy
from olsf.service.server import build_service
from olsf.service.settings import Settings
from olsf.simulator import trace
from olsf.simulator.instances import generate
from olsf.simulator.simulation import Simulation

KINDS = (trace.OrderOpen, trace.Travel, trace.Handle, trace.Pick, trace.OrderDone)


@pytest.fixture(scope="module")
def both(tmp_path_factory):
    """The simulator's trace file (its events as JSON) and the live view's trace, of one shift."""
    service = build_service(Settings(policy="csgh", deadline_ms=30_000))
    policy = InProcessPolicy(service)
    sim = Simulation(generate("S-1", "hai", 0), policy, trace=True, observer=policy.observe)
    summary = sim.run()
    last = {"request_id": "last", "events": policy.outbox.take()}  # what happened after the last decision
    service.report("w", schemas.EventsRequest.model_validate(last))
    path = tmp_path_factory.mktemp("trace") / "sim.jsonl"
    sim.write_trace(path)
    records = [json.loads(line) for line in path.read_text().splitlines()]
    live = LiveTrace(sim.instance, "csgh", service.warehouses["w"].generation)
    live.extend(service.store.tail("w", 0))
    return records[1:-1], live.trace(), summary


def test_every_event_of_the_simulators_trace_is_one_of_the_schemas_kinds(both):
    records, _, _ = both
    assert {r["type"] for r in records} == {"order_open", "travel", "load", "unload", "pick", "order_done"}
    for n, record in enumerate(records):
        event = trace.event_from_json(record, f"line {n + 2}")
        assert isinstance(event, KINDS) and event.to_json() == record  # no field more, none less


def test_every_event_of_the_live_trace_is_one_of_the_schemas_kinds(both):
    _, live, _ = both
    assert live["header"]["format"] == trace.TRACE_FORMAT
    for n, event in enumerate(live["events"]):
        assert isinstance(event, KINDS)
        assert trace.event_from_json(json.loads(json.dumps(event.to_json())), f"event {n}") == event
    starts = [e.start for e in live["events"]]
    assert starts == sorted(starts)  # in the format's order


def test_both_traces_show_the_same_decisions(both):
    records, live, summary = both
    simulated = [trace.event_from_json(r, "") for r in records]

    def of(events, kind, key):
        return Counter(key(e) for e in events if isinstance(e, kind))

    opened = lambda e: (e.t, e.order, e.station)
    loaded = lambda e: (e.type, e.robot, e.tote, e.t_end, e.place)
    assert of(live["events"], trace.OrderOpen, opened) == of(simulated, trace.OrderOpen, opened)
    assert of(live["events"], trace.Handle, loaded) == of(simulated, trace.Handle, loaded)
    done = lambda e: (e.order, e.station)
    assert of(live["events"], trace.OrderDone, done) == of(simulated, trace.OrderDone, done)
    assert live["summary"]["z_final"] == summary.z_final > 0


def test_a_trace_line_outside_the_schema_is_refused_naming_it():
    good = {"type": "order_open", "t": 1.0, "order": "O1", "station": "W0"}
    assert trace.event_from_json(good, "x") == trace.OrderOpen(1.0, "O1", "W0")
    for bad, words in [
        ({**good, "type": "teleport"}, "unknown event type"),
        ({k: v for k, v in good.items() if k != "station"}, "needs station"),
        ({**good, "t": "soon"}, "t must be a number"),
        ({"type": "load", "robot": "R", "tote": "T", "t_start": 0, "t_end": 1, "loc": [1, 2]}, "loc must be"),
    ]:
        with pytest.raises(trace.TraceError, match=words):
            trace.event_from_json(bad, "trace.jsonl: line 3")
