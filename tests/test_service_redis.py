"""With Redis, a restarted service recovers every warehouse and gives the same next decisions."""

import pytest
import redis
from redis_fixture import redis_url  # noqa: F401  (the fixture)
from service_helpers import Driven, LiveService, Recording, client, register

from olsf.policies.registry import make_policy
from olsf.service.errors import Unavailable
from olsf.service.remote import RemotePolicy
from olsf.service.settings import Settings
from olsf.service.state_store import Lost, MemoryStore, RedisStore, RequestKey, Stale
from olsf.simulator.instances import generate
from olsf.simulator.simulation import Simulation


def _settings(url):
    return Settings(policy="csgh", redis_url=url, deadline_ms=30_000)


def test_restart_recovers_and_decides_the_same(redis_url):  # noqa: F811
    redis.Redis.from_url(redis_url).flushdb()
    instance = generate("L-1", "hai", 2)
    local = Recording(make_policy("csgh"))
    reference = Simulation(instance, local).run()

    first = LiveService(_settings(redis_url))
    services = [first]
    remote = RemotePolicy(first.rest_url, "restart")

    def restart(n):
        if n in (25, 60):  # stop the service and go on with a new one on the same Redis
            services[-1].stop()
            services.append(LiveService(_settings(redis_url)))
            assert "restart" in services[-1].service.warehouses
            remote.switch(services[-1].grpc_url if n == 60 else services[-1].rest_url)

    driven = Driven(remote, restart)
    try:
        summary = Simulation(instance, driven, observer=remote.observe).run()
    finally:
        services[-1].stop()
    got = driven.got
    assert len(services) == 3
    assert got == local.decisions
    assert summary.z_final == reference.z_final


def test_redis_store_round_trip(redis_url):  # noqa: F811
    store = RedisStore(redis_url, prefix="t-roundtrip:")
    store.register("w", {"instance": {"x": 1}, "order_book_closed": False}, "r1", {"digest": "d", "response": {"a": 1}})
    r2, r4 = RequestKey("", "r2"), RequestKey("", "r4")
    store.append("w", {"events": []}, r2, {"digest": "e", "response": {"b": 2}}, generation="", length=0)
    with pytest.raises(Stale):  # the log is 1 long now: a process that holds 0 entries is behind
        store.append("w", {"events": []}, r4, {"digest": "g", "response": {}}, generation="", length=0)
    with pytest.raises(Lost):  # another registration than the one the process holds
        store.append("w", {"events": []}, r4, {"digest": "g", "response": {}}, generation="other", length=1)
    assert store.request("w", r4) is None
    [w] = store.load_all()
    assert w.warehouse_id == "w" and w.log == [{"events": []}] and w.registration["order_book_closed"] is False
    assert (
        store.request("w", r2) == {"digest": "e", "response": {"b": 2}}
        and store.request("w", RequestKey("", "zz")) is None
    )
    assert store.request("w", RequestKey(None, "r1")) == {"digest": "d", "response": {"a": 1}}  # the registration's
    assert store.request("w", RequestKey(None, "r2")) is None and store.request("w", RequestKey("x", "r2")) is None
    store.register("w", {"instance": {"x": 2}, "order_book_closed": True}, "r3", {"digest": "f", "response": {}})
    assert store.load_all()[0].log == []  # a replaced warehouse starts a new log


@pytest.mark.parametrize("kind", ["memory", "redis"])
def test_a_lease_carries_the_version_and_an_append_releases_it(kind, request):
    """One round trip takes the lease and reads the version it guards; one appends and
    releases: a refused append keeps the lease (the request reloads under it)."""
    if kind == "memory":
        store, other = MemoryStore(), None
    else:
        url = request.getfixturevalue("redis_url")
        store = RedisStore(url, prefix="t-lease:", lease_wait_s=0.2)
        other = RedisStore(url, prefix="t-lease:", lease_wait_s=0.2)  # another process
    assert store.lease("w").version is None  # no such warehouse
    store.register("w", {"instance": {}, "order_book_closed": False, "generation": "g"}, "r0", {"digest": "d"})
    lease = store.lease("w")
    assert lease.version == ("g", 0) == store.version("w")
    with pytest.raises(Stale):
        store.append("w", {"e": 1}, RequestKey("g", "r1"), {"digest": "x"}, generation="g", length=5, release=lease)
    if other is not None:
        with pytest.raises(Unavailable, match="held by another service process"):
            other.lease("w")  # refused: still held
    store.append("w", {"e": 1}, RequestKey("g", "r1"), {"digest": "x"}, generation="g", length=0, release=lease)
    assert store.version("w") == ("g", 1)
    if other is not None:
        taken = other.lease("w")  # released with the append
        assert taken.version == ("g", 1)
        other.release("w", taken)


def test_retry_after_restart_returns_the_first_response(redis_url):  # noqa: F811
    redis.Redis.from_url(redis_url).flushdb()
    first = client(_settings(redis_url))
    assert register(first, "idem").status_code == 200
    answer = first.post("/v1/warehouses/idem:assign", json={"request_id": "a1"}).json()
    restarted = client(_settings(redis_url))  # a new service on the same Redis
    summary = restarted.get("/v1/warehouses/idem").json()
    assert summary["decisions"] == 1 and summary["robots"]["busy"] == len(answer["decision"]["robot_plans"])
    assert restarted.post("/v1/warehouses/idem:assign", json={"request_id": "a1"}).json() == answer
    assert restarted.get("/v1/warehouses/idem").json() == summary  # the retry changed nothing
    r = restarted.post("/v1/warehouses/idem:assign", json={"request_id": "a1", "deadline_ms": 10})
    assert r.status_code == 409 and r.json()["error"]["field"] == "request_id"
    assert register(restarted, "idem").json()["replaced"] is False  # the registration's retry too
