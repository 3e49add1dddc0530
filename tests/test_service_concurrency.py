"""Concurrent assigns for one warehouse never hand out a tote, slot, order or robot twice."""

from concurrent.futures import ThreadPoolExecutor

import httpx
import pytest
import redis
from redis_fixture import redis_url  # noqa: F401  (the fixture)
from service_helpers import live_service

from olsf.service.settings import Settings
from olsf.simulator import instance_io
from olsf.simulator.instances import generate


@pytest.mark.parametrize("store", ["memory", "redis"])
def test_concurrent_assigns_never_double_book(store, request):
    settings = Settings(policy="csgh", deadline_ms=30_000)
    if store == "redis":
        url = request.getfixturevalue("redis_url")
        redis.Redis.from_url(url).flushdb()
        settings = Settings(policy="csgh", deadline_ms=30_000, redis_url=url)
    inst = generate("L-3", "hai", 0)  # 20 robots, 5 stations
    with live_service(settings) as svc, httpx.Client(base_url=svc.rest_url, timeout=60) as c:
        body = {"request_id": "reg", "instance": instance_io.to_json(inst), "order_book_closed": True}
        assert c.put("/v1/warehouses/c1", json=body).status_code == 200

        def assign(k):
            r = c.post("/v1/warehouses/c1:assign", json={"request_id": f"a{k}"})
            assert r.status_code == 200, r.text
            return r.json()

        with ThreadPoolExecutor(32) as pool:
            responses = list(pool.map(assign, range(64)))
        summary = c.get("/v1/warehouses/c1").json()
    assert sorted(r["epoch"] for r in responses) == list(range(1, 65))  # one after the other
    orders, totes, robots = [], [], []
    per_station = {}
    for r in responses:
        d = r["decision"]
        orders += [o["order"] for o in d["open_orders"]]
        totes += [m["tote"] for m in d["tote_moves"]]
        robots += [p["robot"] for p in d["robot_plans"]]
        for o in d["open_orders"]:
            per_station[o["station"]] = per_station.get(o["station"], 0) + 1
    assert len(orders) == len(set(orders)) and len(totes) == len(set(totes)) and len(robots) == len(set(robots))
    slots = {s.id: s.slots for s in inst.layout.stations}
    assert all(n <= slots[s] for s, n in per_station.items())
    assert robots and len(robots) <= len(inst.robots)
    assert summary["robots"]["busy"] == len(robots) and summary["orders"]["open"] == len(orders)
