"""The REST path of a mutating call (issue 25): what it costs the event loop, and that the
operations answered outside FastAPI's router (``rest.Mutations``) answer as a route would."""

from __future__ import annotations

import hashlib
import json

import anyio.to_thread
import fastapi.routing
import pytest
from fastapi.testclient import TestClient
from service_helpers import client, register

from olsf.service import schemas
from olsf.service.large_requests import digest
from olsf.service.rest import create_app
from olsf.service.server import build_service
from olsf.service.settings import Settings


def test_a_mutating_call_hands_over_to_a_thread_once_and_solves_no_dependencies(monkeypatch):
    """Each sync dependency ran in the threadpool, and the body was parsed in one worker
    thread and decided in another: five hand-overs per assign, each a wake-up of the event
    loop and a worker (most of the event loop's CPU per assign). Now one, and FastAPI's
    dependency solving is not run for the mutating operations at all."""
    c = client()
    assert register(c).status_code == 200
    hops, solved = [], []
    run_sync, solve = anyio.to_thread.run_sync, fastapi.routing.solve_dependencies

    async def counted_run_sync(func, *args, **kw):
        hops.append(getattr(func, "__name__", repr(func)))
        return await run_sync(func, *args, **kw)

    async def counted_solve(*args, **kw):
        solved.append(1)
        return await solve(*args, **kw)

    monkeypatch.setattr(anyio.to_thread, "run_sync", counted_run_sync)
    monkeypatch.setattr(fastapi.routing, "solve_dependencies", counted_solve)
    assert c.post("/v1/warehouses/w1/events", json={"request_id": "e1", "events": []}).status_code == 200
    assert c.post("/v1/warehouses/w1:assign", json={"request_id": "a1"}).status_code == 200
    assert hops == ["answer", "answer"] and solved == []
    assert c.get("/v1/warehouses/w1").status_code == 200  # a read is still a FastAPI route
    assert solved


def test_a_bug_in_a_mutating_call_is_a_500_and_reaches_the_server(monkeypatch):
    """As Starlette's ServerErrorMiddleware does for a route: the error body and its count,
    and the exception raised on to the server (which logs it)."""
    service = build_service(Settings(policy="csgh", deadline_ms=30_000))
    app = create_app(service)
    c = TestClient(app, raise_server_exceptions=False)
    assert register(c).status_code == 200

    def broken(warehouse_id, request):
        raise RuntimeError("a bug")

    monkeypatch.setattr(service, "assign", broken)
    r = c.post("/v1/warehouses/w1:assign", json={"request_id": "a1"})
    assert r.status_code == 500 and r.json()["error"]["code"] == "internal", r.text
    assert 'olsf_errors_total{code="internal",transport="rest"} 1.0' in c.get("/metrics").text
    with pytest.raises(RuntimeError, match="a bug"):
        TestClient(app).post("/v1/warehouses/w1:assign", json={"request_id": "a2"})


def test_a_mutating_call_is_refused_in_the_order_of_its_checks():
    """The key first (nothing else is looked at), then the warehouse id (a 422 naming it, the
    body unread), then the body; only a call past the key and the id is counted."""
    c = client(Settings(policy="csgh", deadline_ms=30_000, api_key="k"))
    r = c.post("/v1/warehouses/-bad:assign", content=b"{bad", headers={"x-api-key": "wrong"})
    assert r.status_code == 401
    r = c.post("/v1/warehouses/-bad:assign", content=b"{bad", headers={"x-api-key": "k"})
    assert r.status_code == 422 and r.json()["error"]["field"] == "warehouse_id", r.text
    r = c.post("/v1/warehouses/w1:assign", content=b"{bad", headers={"x-api-key": "k"})
    assert r.status_code == 422 and r.json()["error"]["message"] == "the body is not valid JSON"
    text = c.get("/metrics").text
    assert 'olsf_requests_total{operation="assign",transport="rest"} 1.0' in text


def test_a_small_request_is_hashed_in_one_dump_as_the_digest_defines():
    """The digest of an assign (one dump, where a large request is dumped in pieces) is that of
    the operation and the fields the client set, as canonical JSON: unset fields stay out, so
    an absent ``now_s`` and an explicit null differ."""
    events = [
        {"type": "order_arrived", "t": 1.0, "order": {"id": "O1", "lines": [{"sku": "S1", "qty": 2}]}},
        {"type": "robot_departed", "t": 2.0, "robot": "R1", "to": [1.0, 2.5]},
        {"type": "pick_started", "t": 3.0, "station": "W0", "tote": "T1", "picks": [{"order": "O1", "qty": 1}]},
    ]
    for body in ({"request_id": "a", "events": events}, {"request_id": "b", "events": events, "now_s": None}):
        request = schemas.AssignRequest.model_validate(body)
        sent = {k: v for k, v in body.items() if k != "request_id"}  # what the client sent, as it sent it
        text = json.dumps({"operation": "AssignRequest", "body": sent}, sort_keys=True, separators=(",", ":"))
        assert digest(request) == hashlib.sha256(text.encode()).hexdigest()
    assert digest(schemas.AssignRequest.model_validate({"request_id": "a", "events": events})) != digest(
        schemas.AssignRequest.model_validate({"request_id": "a", "events": events, "now_s": None})
    )
    assert "arrival_s" not in text  # (an order's unset arrival is not in its digest)
