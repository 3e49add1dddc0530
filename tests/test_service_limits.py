"""What one request may cost the others: an event's time far ahead of the warehouse's, a
registration over the request limit, and parsing that would hold the event loop (issue 24)."""

from __future__ import annotations

import asyncio
import json

import pytest
from service_helpers import client, instance_json, register

from olsf.service import rest, schemas


@pytest.fixture
def c():
    return client()


def _summary(c):
    return c.get("/v1/warehouses/w1").json()


@pytest.mark.parametrize(
    "body,field",
    [
        ({"events": [{"type": "order_book_closed", "t": 1e9}]}, "events[0].t"),
        ({"events": [{"type": "order_book_closed", "t": 5.0}, {"type": "order_book_closed", "t": 1e9}]}, "events[1].t"),
        ({"now_s": 1e9}, "now_s"),
    ],
)
def test_a_time_far_ahead_of_the_warehouse_is_refused(c, body, field):
    """t = 1e9 (a Unix time, or milliseconds) moved the warehouse's clock past every later
    event, and each was then refused as back in time: the warehouse was lost until registered
    again. Now a time more than a day ahead is a 422 naming the field, and nothing changes."""
    register(c)
    before = _summary(c)
    r = c.post("/v1/warehouses/w1:assign", json={"request_id": "a1", **body})
    assert r.status_code == 422, r.text
    error = r.json()["error"]
    assert error["field"] == field and "86400" in error["message"]
    assert _summary(c) == before
    assert c.post("/v1/warehouses/w1:assign", json={"request_id": "a2", "now_s": 10.0}).status_code == 200


def test_a_registration_over_the_request_limit_is_413(c):
    """A registration of 16 MB took seconds and most of a GB; a body over the limit is
    refused before it is parsed, with the limit in the message."""
    body = {"request_id": "r", "instance": instance_json(), "order_book_closed": True}
    body["instance"]["padding"] = "x" * (schemas.MAX_REQUEST_BYTES + 1)  # (extra instance fields are ignored)
    r = c.put("/v1/warehouses/w1", content=json.dumps(body), headers={"content-type": "application/json"})
    assert r.status_code == 413, r.text
    error = r.json()["error"]
    assert error["code"] == "validation_error" and str(schemas.MAX_REQUEST_BYTES) in error["message"]
    assert c.get("/v1/warehouses/w1").status_code == 404


def test_bodies_are_parsed_off_the_event_loop(c, monkeypatch):
    """A request's body is validated in a worker thread, not on the event loop, so a large
    registration does not stall every other request (health, other warehouses) meanwhile."""
    on_loop = []
    parse = rest.parse_body

    def watched(model, raw):
        try:
            asyncio.get_running_loop()
            on_loop.append(model.__name__)
        except RuntimeError:
            on_loop.append(None)
        return parse(model, raw)

    monkeypatch.setattr(rest, "parse_body", watched)
    assert register(c).status_code == 200
    assert c.post("/v1/warehouses/w1/events", json={"request_id": "e1", "events": []}).status_code == 200
    assert c.post("/v1/warehouses/w1:assign", json={"request_id": "a1"}).status_code == 200
    r = c.post("/v1/warehouses/w1:assign", json={"request_id": "a2", "now_s": -1})
    assert r.status_code == 422 and r.json()["error"]["field"] == "now_s"  # errors as before
    assert on_loop == [None, None, None, None]  # every body parsed, none on the loop


def test_the_live_view_is_built_outside_the_warehouse_lock(monkeypatch):
    """The view read and rendered the whole log holding the warehouse's lock (hundreds of
    milliseconds at the end of an L-15 shift, every 5 s per open tab): every decision waited.
    Now the lock is held only to read where the log ends; the page is built after it, and
    each view reads only the entries the previous one had not."""
    from fastapi.testclient import TestClient

    from olsf.service import live_view
    from olsf.service.rest import create_app
    from olsf.service.server import build_service
    from olsf.service.settings import Settings

    service = build_service(Settings(policy="csgh", deadline_ms=30_000))
    c = TestClient(create_app(service))
    register(c)
    assert c.post("/v1/warehouses/w1:assign", json={"request_id": "a1"}).status_code == 200
    held, read = [], []
    page, tail = live_view.page, service.store.tail

    def watched_page(*args):
        lock = service.warehouses["w1"].lock
        free = lock.acquire(blocking=False)  # a decision could take it now
        held.append(not free)
        if free:
            lock.release()
        return page(*args)

    monkeypatch.setattr(live_view, "page", watched_page)
    monkeypatch.setattr(service.store, "tail", lambda wid, start: read.append(start) or tail(wid, start))
    assert c.get("/v1/warehouses/w1/view").status_code == 200
    assert c.post("/v1/warehouses/w1:assign", json={"request_id": "a2", "now_s": 5.0}).status_code == 200
    r = c.get("/v1/warehouses/w1/view")
    assert r.status_code == 200 and held == [False, False]
    assert read == [0, 1]  # the second view read the one entry logged since the first
    monkeypatch.undo()
    fresh = TestClient(create_app(build_service(Settings(policy="csgh"), store=service.store)))
    assert fresh.get("/v1/warehouses/w1/view").text == r.text  # built in two steps, as from the whole log


def test_a_large_request_is_dumped_and_hashed_in_pieces_as_a_whole():
    """The registration's dump and idempotency digest, taken a piece at a time (no one call
    holds the GIL for long), are those of one dump: a retry after an upgrade is still a retry."""
    import hashlib

    from olsf.service.large_requests import LONG_LIST, digest, dump_in_pieces

    body = {"request_id": "r", "instance": instance_json("L-15x4", orders=False), "order_book_closed": True}
    request = schemas.RegisterRequest.model_validate(body)
    assert len(request.instance["totes"]) > LONG_LIST  # the long lists are hashed in pieces
    assert dump_in_pieces(request) == request.model_dump(mode="json")  # the instance as it came, in one piece
    events = [{"type": "order_book_closed", "t": 1.0}] * (LONG_LIST + 5)
    for req in (request, schemas.AssignRequest.model_validate({"request_id": "a", "events": events, "now_s": 2})):
        whole = {
            "operation": type(req).__name__,
            "body": req.model_dump(mode="json", exclude={"request_id"}, exclude_unset=True),
        }
        text = json.dumps(whole, sort_keys=True, separators=(",", ":"))
        assert digest(req) == hashlib.sha256(text.encode()).hexdigest()


def test_a_body_that_is_not_utf8_is_a_400(c):
    register(c)
    r = c.post(
        "/v1/warehouses/w1:assign", content=b'{"request_id": "\xff"}', headers={"content-type": "application/json"}
    )
    assert (
        r.status_code == 400
        and r.json()["error"]["code"] == "validation_error"
        and "UTF-8" in r.json()["error"]["message"]
    )
    assert _summary(c)["decisions"] == 0
