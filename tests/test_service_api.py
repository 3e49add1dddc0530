"""The REST API in-process: registration, events, assign, bad input, idempotency, auth, metrics."""

import pytest
from fastapi.testclient import TestClient
from service_helpers import client, instance_json, register

from olsf.service.rest import create_app
from olsf.service.server import build_service
from olsf.service.settings import Settings


@pytest.fixture
def c():
    return client()


def test_register_assign_summary(c):
    r = register(c)
    assert r.status_code == 200, r.text
    assert r.json()["summary"]["orders"]["pending"] == 10
    r = c.post("/v1/warehouses/w1:assign", json={"request_id": "a1"})
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["policy"] == dict.fromkeys(("order", "tote", "hold", "robot"), "csgh-rule")  # C-SGH's rule, each stage
    assert body["fallback_reason"] is None
    assert body["decision"]["open_orders"] and body["decision"]["robot_plans"]
    assert {"total", "policy", "apply", "events"} <= set(body["timing_ms"])
    stop = body["decision"]["robot_plans"][0]["stops"][0]
    assert stop["action"] == "load" and len(stop["loc"]) == 3
    s = c.get("/v1/warehouses/w1").json()
    assert s["decisions"] == 1 and s["orders"]["open"] == len(body["decision"]["open_orders"])
    assert s["robots"]["busy"] == len(body["decision"]["robot_plans"])
    assert c.get("/healthz").json() == {"status": "ok"}
    assert c.get("/readyz").json()["status"] == "ready"


def test_replace(c):
    register(c)
    c.post("/v1/warehouses/w1:assign", json={"request_id": "a1"})
    r = register(c, rid="r-reg-2", name="S-2")
    assert r.json()["replaced"] is True and r.json()["summary"]["decisions"] == 0


def test_unknown_warehouse_404(c):
    r = c.post("/v1/warehouses/nope:assign", json={"request_id": "a1"})
    assert r.status_code == 404 and r.json()["error"]["field"] == "warehouse_id"
    assert c.get("/v1/warehouses/nope").status_code == 404


@pytest.mark.parametrize(
    "mutate,field",
    [
        (lambda d: d["instance"]["totes"][0].update(qty=-1), "instance.totes[0].qty"),
        (lambda d: d["instance"]["totes"][1].update(id=d["instance"]["totes"][0]["id"]), "instance.totes[1].id"),
        (lambda d: d["instance"].update(system="kiva"), "instance.system"),
        (lambda d: d["instance"]["layout"].pop("bays"), "instance.layout.bays"),
        (lambda d: d["instance"]["totes"][0].update(loc=[0, 0]), "instance.totes[0].loc"),
        (lambda d: d["instance"]["totes"][0].update(loc=[999, 0, 0]), "instance.totes[0].loc"),
        (lambda d: d["instance"]["orders"][0]["lines"][0].update(qty="2"), "instance.orders[0].lines[0].qty"),
        (lambda d: d.update(request_id=""), "request_id"),
        (lambda d: d.update(extra=1), "extra"),
    ],
)
def test_bad_register_422_names_field(c, mutate, field):
    body = {"request_id": "r", "instance": instance_json()}
    mutate(body)
    r = c.put("/v1/warehouses/w1", json=body)
    assert r.status_code == 422, r.text
    assert r.json()["error"]["field"] == field
    assert c.get("/v1/warehouses/w1").status_code == 404  # nothing registered


def test_bad_path_and_json(c):
    assert c.put("/v1/warehouses/bad id!", json={}).status_code == 422
    r = c.post("/v1/warehouses/w1/events", content=b"{not json", headers={"content-type": "application/json"})
    assert r.status_code == 422


def _state(c):
    s = c.get("/v1/warehouses/w1").json()
    return s["orders"], s["totes"], s["robots"], s["events_applied"], s["now_s"]


def test_contradicting_event_409_changes_nothing(c):
    register(c)
    decision = c.post("/v1/warehouses/w1:assign", json={"request_id": "a1"}).json()["decision"]
    plan = decision["robot_plans"][0]
    first = plan["stops"][0]
    before = _state(c)
    # the first stop loads a tote from storage; reporting it arrived at a station it was never
    # carried to is a contradiction
    events = [
        {"type": "robot_departed", "t": 1.0, "robot": plan["robot"], "to": [0.0, 0.0]},
        {"type": "tote_arrived", "t": 2.0, "robot": plan["robot"], "tote": first["tote"], "station": "W0"},
    ]
    r = c.post("/v1/warehouses/w1/events", json={"request_id": "e1", "events": events})
    assert r.status_code == 409, r.text
    assert r.json()["error"]["field"] == "events[1].tote"
    assert _state(c) == before  # the valid first event was not applied either
    # a tote loaded by a robot whose plan does not carry it
    other = next(p for p in decision["robot_plans"][1:] if p["stops"][0]["tote"] != first["tote"])
    r = c.post(
        "/v1/warehouses/w1/events",
        json={
            "request_id": "e2",
            "events": [{"type": "tote_loaded", "t": 1.0, "robot": other["robot"], "tote": first["tote"]}],
        },
    )
    assert r.status_code == 409 and r.json()["error"]["field"] == "events[0].tote"
    r = c.post(
        "/v1/warehouses/w1/events",
        json={
            "request_id": "e3",
            "events": [{"type": "order_arrived", "t": 1.0, "order": {"id": "X", "lines": [{"sku": "nope", "qty": 1}]}}],
        },
    )
    assert r.status_code == 409 and r.json()["error"]["field"] == "events[0].order.id"  # the order book is closed
    r = c.post("/v1/warehouses/w1/events", json={"request_id": "e4", "events": [{"type": "teleported", "t": 1.0}]})
    assert r.status_code == 422 and r.json()["error"]["field"].startswith("events[0]")
    assert _state(c) == before


def test_events_apply(c):
    register(c)
    plan = c.post("/v1/warehouses/w1:assign", json={"request_id": "a1"}).json()["decision"]["robot_plans"][0]
    load = plan["stops"][0]
    events = [
        {"type": "robot_departed", "t": 4.0, "robot": plan["robot"], "to": [1.2, 2.4]},
        {"type": "load_started", "t": 9.0, "robot": plan["robot"], "tote": load["tote"]},
        {"type": "tote_loaded", "t": 14.0, "robot": plan["robot"], "tote": load["tote"]},
    ]
    r = c.post("/v1/warehouses/w1/events", json={"request_id": "e1", "events": events})
    assert r.status_code == 200, r.text
    s = r.json()["summary"]
    assert s["totes"]["robot"] == 1 and s["now_s"] == 14.0 and s["events_applied"] == 3
    # time order
    r = c.post(
        "/v1/warehouses/w1/events", json={"request_id": "e2", "events": [{"type": "order_book_closed", "t": 1.0}]}
    )
    assert r.status_code == 409 and r.json()["error"]["field"] == "events[0].t"


def test_retry_returns_first_response_and_changes_nothing(c):
    register(c)
    first = c.post("/v1/warehouses/w1:assign", json={"request_id": "a1"}).json()
    before = _state(c)
    again = c.post("/v1/warehouses/w1:assign", json={"request_id": "a1"}).json()
    assert again == first
    assert _state(c) == before and c.get("/v1/warehouses/w1").json()["decisions"] == 1
    assert register(c).json()["replaced"] is False  # the registration's retry too: not replaced again
    assert c.get("/v1/warehouses/w1").json()["decisions"] == 1
    r = c.post("/v1/warehouses/w1:assign", json={"request_id": "a1", "now_s": 5.0})
    assert r.status_code == 409 and r.json()["error"]["field"] == "request_id"


def test_a_response_stored_before_the_hold_part_still_answers_a_retry():
    """A retry is answered from the store; a response stored before ``policy.hold`` existed
    reads as it was: its hold stage decided by what decided its tote stage."""
    from olsf.service.schemas import PolicyParts

    old = PolicyParts.model_validate({"order": "bq+csgh", "tote": "bq", "robot": "bq"})
    assert (old.order, old.tote, old.hold, old.robot) == ("bq+csgh", "bq", "bq", "bq")


def test_api_key():
    c = client(Settings(policy="csgh", api_key="s3cret"))
    body = {"request_id": "r", "instance": instance_json()}
    r = c.put("/v1/warehouses/w1", json=body)
    assert r.status_code == 401 and r.json()["error"]["code"] == "unauthenticated"
    assert c.put("/v1/warehouses/w1", json=body, headers={"x-api-key": "wrong"}).status_code == 401
    assert c.put("/v1/warehouses/w1", json=body, headers={"x-api-key": "s3cret"}).status_code == 200
    assert c.post("/v1/warehouses/w1:assign", json={"request_id": "a"}).status_code == 401
    assert c.post("/v1/warehouses/w1/events", json={"request_id": "e", "events": []}).status_code == 401
    assert c.get("/v1/warehouses/w1").status_code == 200  # reading needs no key
    assert c.get("/metrics").status_code == 200


def test_production_settings_refuse_unsafe():
    with pytest.raises(ValueError, match="OLSF_API_KEY"):
        Settings(env="production", redis_url="redis://127.0.0.1:1")
    with pytest.raises(ValueError, match="OLSF_REDIS_URL"):
        Settings(env="production", api_key="k")


def test_metrics_exported(c):
    register(c)
    total_ms = c.post("/v1/warehouses/w1:assign", json={"request_id": "a1"}).json()["timing_ms"]["total"]
    c.post("/v1/warehouses/nope:assign", json={"request_id": "a1"})
    text = c.get("/metrics").text
    # one assign observed, with its labels; the histogram's time covers the decision's own
    # (no bucket is asserted: which one an assign lands in is the machine's speed, not the code's)
    assert 'olsf_assign_duration_seconds_count{policy="csgh",transport="rest"} 1.0' in text
    assert 'olsf_assign_duration_seconds_bucket{le="+Inf",policy="csgh",transport="rest"} 1.0' in text
    observed = next(line for line in text.splitlines() if line.startswith("olsf_assign_duration_seconds_sum"))
    observed = float(observed.split()[1])
    assert observed >= total_ms / 1000.0 > 0
    assert 'le="0.0005"' in text and 'le="0.25"' in text
    assert 'olsf_requests_total{operation="assign",transport="rest"} 2.0' in text
    assert 'olsf_errors_total{code="not_found",transport="rest"} 1.0' in text
    open_orders = float(next(line.split()[1] for line in text.splitlines() if line.startswith("olsf_open_orders ")))
    busy = float(next(line.split()[1] for line in text.splitlines() if line.startswith("olsf_busy_robots ")))
    assert open_orders > 0 and busy > 0


def test_body_limit():
    c = TestClient(create_app(build_service(Settings(policy="csgh")), max_body_bytes=1000))
    r = c.put("/v1/warehouses/w1", json={"request_id": "r", "instance": instance_json()})
    assert r.status_code == 413 and r.json()["error"]["code"] == "validation_error"

    def chunks():
        yield b'{"request_id": "r", "events": ['
        for _ in range(100):
            yield b'{"type": "order_book_closed", "t": 1.0},'
        yield b'{"type": "order_book_closed", "t": 1.0}]}'

    r = c.post("/v1/warehouses/w1/events", content=chunks(), headers={"content-type": "application/json"})
    assert r.status_code == 413
    r = c.post(
        "/v1/warehouses/w1/events",
        content=iter([b'{"request_id": "r", ', b'"events": []}']),
        headers={"content-type": "application/json"},
    )
    assert r.status_code == 404  # a small chunked body goes through


def test_without_the_key_nothing_is_parsed():
    """With a key set, a keyless mutating call is a 401 before its body is read: bad JSON
    is a 401 (not a 422), and the ASGI app never receives a byte of the body."""
    c = client(Settings(policy="csgh", api_key="s3cret"))
    r = c.post("/v1/warehouses/w1:assign", content=b"{bad", headers={"content-type": "application/json"})
    assert r.status_code == 401 and r.json()["error"]["code"] == "unauthenticated"
    assert 'olsf_errors_total{code="unauthenticated",transport="rest"} 1.0' in c.get("/metrics").text

    import asyncio

    app = create_app(build_service(Settings(policy="csgh")), "s3cret")
    read, sent = [], []

    async def receive():  # a 57 MB body, declared; reading any of it fails the test
        read.append(1)
        return {"type": "http.request", "body": b"x" * 10, "more_body": True}

    async def send(message):
        sent.append(message)

    scope = {
        "type": "http", "method": "PUT", "path": "/v1/warehouses/w1", "raw_path": b"/v1/warehouses/w1",
        "query_string": b"", "headers": [(b"content-length", b"57000000"), (b"content-type", b"application/json")],
        "http_version": "1.1", "scheme": "http", "server": ("t", 80), "client": ("c", 1), "root_path": "",
    }  # fmt: skip
    asyncio.run(app(scope, receive, send))
    assert sent[0]["status"] == 401 and not read


def test_routing_errors_use_the_error_shape(c):
    r = c.get("/v2/nothing")
    assert r.status_code == 404 and r.json()["error"]["code"] == "not_found"
    r = c.delete("/v1/warehouses/w1")
    assert r.status_code == 405 and r.json()["error"]["code"] == "method_not_allowed" and "GET" in r.headers["allow"]


def test_every_field_of_the_published_schema_is_described():
    """The reference (make api-docs, generated clients) has a description, with its unit,
    for every field; a new field without one fails here."""
    from olsf.service.contract import openapi

    components = openapi()["components"]["schemas"]
    undescribed = [
        f"{model}.{field}"
        for model, schema in components.items()
        for field, prop in schema.get("properties", {}).items()
        if not prop.get("description")
    ]
    assert undescribed == []
    assert "(s)" in components["ToteStoredBody"]["properties"]["t"]["description"]
    assert "(m/s)" in components["RobotModelBody"]["properties"]["v_floor_mps"]["description"]


def test_requests_are_counted_once_past_their_key_and_their_id():
    """Request counting is declared once for the routes (a dependency after authorisation):
    a view refused for its key, or a read of a malformed id, is not counted."""
    c = client(Settings(policy="csgh", api_key="s3cret"))
    body = {"request_id": "r", "instance": instance_json()}
    assert c.put("/v1/warehouses/w1", json=body, headers={"x-api-key": "s3cret"}).status_code == 200
    assert c.get("/v1/warehouses/w1/view?key=wrong").status_code == 401
    assert c.get("/v1/warehouses/w1/view?key=s3cret").status_code == 200
    assert c.get("/v1/warehouses/w1").status_code == 200
    assert c.get("/v1/warehouses/bad id!").status_code == 422
    text = c.get("/metrics").text
    for operation, n in (("register", 1), ("view", 1), ("summary", 1)):
        assert f'olsf_requests_total{{operation="{operation}",transport="rest"}} {n}.0' in text, operation
