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


def test_two_processes_over_one_redis_serve_one_warehouse_as_one(redis_url):  # noqa: F811
    """Requests alternate between two services over one Redis (as N workers would): each
    brings itself level with the store's log before deciding, so the shift's decisions are
    the single-process ones; concurrent assigns through both never double-book."""
    from service_helpers import Driven, LiveService, Recording

    from olsf.policies.registry import make_policy
    from olsf.service.remote import RemotePolicy
    from olsf.simulator.simulation import Simulation

    redis.Redis.from_url(redis_url).flushdb()
    settings = Settings(policy="csgh", deadline_ms=30_000, redis_url=redis_url)
    instance = generate("L-1", "hai", 5)
    local = Recording(make_policy("csgh"))
    reference = Simulation(instance, local).run()
    a, b = LiveService(settings), LiveService(settings)
    try:
        remote = RemotePolicy(a.rest_url, "two")
        driven = Driven(
            remote, lambda n: remote.switch((a, b)[n % 2].rest_url if n % 3 else b.grpc_url)
        )  # REST on either process, now and then gRPC
        summary = Simulation(instance, driven, observer=remote.observe).run()
        got = driven.got
        assert got == local.decisions and summary.z_final == reference.z_final

        inst = generate("L-3", "hai", 0)
        body = {"request_id": "reg", "instance": instance_io.to_json(inst), "order_book_closed": True}
        with httpx.Client(timeout=60) as c:
            assert c.put(f"{a.rest_url}/v1/warehouses/c2", json=body).status_code == 200

            def assign(k):
                r = c.post(f"{(a, b)[k % 2].rest_url}/v1/warehouses/c2:assign", json={"request_id": f"a{k}"})
                assert r.status_code == 200, r.text
                return r.json()

            with ThreadPoolExecutor(16) as pool:
                responses = list(pool.map(assign, range(32)))
        assert sorted(r["epoch"] for r in responses) == list(range(1, 33))
        totes = [m["tote"] for r in responses for m in r["decision"]["tote_moves"]]
        robots = [p["robot"] for r in responses for p in r["decision"]["robot_plans"]]
        assert len(totes) == len(set(totes)) and len(robots) == len(set(robots))
    finally:
        a.stop()
        b.stop()
