"""Snapshots: recovery, a rejected request and a process catching up cost the log's tail,
not the shift, and decide as the live process would have (issue 12)."""

from __future__ import annotations

import logging
import pickle
from collections import deque

import pytest
import redis
from fastapi.testclient import TestClient
from redis_fixture import redis_url  # noqa: F401  (the fixture)
from service_helpers import Driven, LiveService, register

from olsf.policies.registry import make_policy
from olsf.service import snapshot
from olsf.service.remote import RemotePolicy
from olsf.service.rest import create_app
from olsf.service.server import build_service
from olsf.service.settings import Settings
from olsf.service.state_store import MemoryStore, RedisStore
from olsf.simulator.instances import generate
from olsf.simulator.simulation import Simulation

EVERY = 40


def _client(settings, store=None):
    service = build_service(settings, store=store or MemoryStore())
    return TestClient(create_app(service)), service


class Counted:
    """``csgh`` whose decide calls are counted; it remembers and replays through ``csgh``."""

    def __init__(self):
        self.inner, self.name, self.decides = make_policy("csgh"), "counted-csgh", 0

    def reset(self, instance, seed):
        self.inner.reset(instance, seed)

    def decide(self, state, deadline=None):
        self.decides += 1
        return self.inner.decide(state, deadline)

    def replay(self, state, decision):
        self.inner.replay(state, decision)

    def memory(self):
        return self.inner.memory()

    def restore(self, memory):
        self.inner.restore(memory)


def _shift(settings, store, *, restart_at=None, factory=None, instance=None):
    """One L-1 shift through the service; with ``restart_at``, a new service on the same
    store takes over after that many decisions. The decisions, and the services."""
    instance = instance or generate("L-1", "hai", 4)
    services = [LiveService(settings, store=store, policy_factory=factory)]
    remote = RemotePolicy(services[0].rest_url, "snap")

    def restart(n):
        if n == restart_at:
            services[-1].service.wait_for_snapshots()
            services[-1].stop()
            services.append(LiveService(settings, store=store, policy_factory=factory))
            remote.switch(services[-1].rest_url)

    driven = Driven(remote, restart)
    try:
        summary = Simulation(instance, driven, observer=remote.observe).run()
    finally:
        services[-1].service.wait_for_snapshots()
        services[-1].stop()
    return driven.got, summary, services


def test_recovery_starts_from_the_snapshot_and_decides_as_the_live_process():
    pytest.importorskip("onnxruntime")
    settings = Settings(policy="bq", deadline_ms=30_000, snapshot_every=EVERY)
    live, z_live, _ = _shift(settings, MemoryStore())
    store = MemoryStore()
    recovered, z_recovered, services = _shift(settings, store, restart_at=150)
    assert recovered == live and z_recovered.z_final == z_live.z_final
    warehouse = services[-1].service.warehouses["snap"]
    stored = store.load("snap")
    assert stored.log_start > 0 and len(stored.log) < EVERY + 1  # loading gives the tail after the snapshot
    assert warehouse.base is not None and warehouse.length == len(store.tail("snap", 0))


def test_recovery_remembers_logged_decisions_without_deciding_again():
    """Before: recovery asked the policy again for every logged decision (11.9 s for an L-15 shift)."""
    policies = []

    def factory(instance):
        policies.append(Counted())
        return policies[-1]

    settings = Settings(policy="counted-csgh", deadline_ms=30_000, snapshot_every=0)  # the whole log replayed
    got, _, services = _shift(settings, MemoryStore(), restart_at=100, factory=factory)
    assert len(services) == 2 and len(policies) == 2
    assert policies[0].decides == 100 and policies[1].decides == len(got) - 100


def test_a_snapshot_round_trip_holds_the_state_and_the_memory():
    c, service = _client(Settings(policy="csgh", deadline_ms=30_000, snapshot_every=0))
    register(c, "w", name="L-1")
    for i in range(30):
        c.post("/v1/warehouses/w:assign", json={"request_id": f"a{i}", "now_s": 5.0 * i})
    warehouse = service.warehouses["w"]
    taken = warehouse.take_snapshot()
    fresh_policies = type(warehouse.policies)(
        make_policy("csgh"), make_policy("csgh"), "csgh"
    )  # a restarted process: reset, then given the memory
    for p in (fresh_policies.primary, fresh_policies.fallback):
        p.reset(warehouse.instance, warehouse.instance.seed)
    _, state = snapshot.restore(taken.data, warehouse.instance, fresh_policies)
    assert fresh_policies.memory() == warehouse.policies.memory() and fresh_policies.memory()["primary"]["popularity"]
    assert state.instance is warehouse.instance
    theirs = {k: v for k, v in vars(state).items() if k != "instance"}
    ours = {k: v for k, v in vars(warehouse.state).items() if k != "instance"}
    assert _canon(theirs) == _canon(ours)


def _canon(value):
    """Plain data of a state's fields (objects by their slots or attributes), for comparing two states."""
    if isinstance(value, dict):
        return {k: _canon(v) for k, v in value.items()}
    if isinstance(value, list | tuple | deque):
        return [_canon(v) for v in value]
    if isinstance(value, set | frozenset):
        return sorted(map(repr, value))
    if hasattr(value, "__slots__") or hasattr(value, "__dict__"):
        names = getattr(value, "__slots__", None) or vars(value)
        return (type(value).__name__, {n: _canon(getattr(value, n)) for n in names if hasattr(value, n)})
    return value


def test_a_snapshot_that_would_run_code_is_refused_and_the_whole_log_replayed(caplog):
    caplog.set_level(logging.WARNING, logger="olsf.service")  # another test may have quietened it

    class Evil:
        def __reduce__(self):
            return (print, ("pwned",))

    with pytest.raises(snapshot.SnapshotError, match=r"may not hold builtins\.print"):
        snapshot.restore(pickle.dumps({"format": snapshot.FORMAT, "x": Evil()}), None)
    store = MemoryStore()
    c, _ = _client(Settings(policy="csgh", deadline_ms=30_000, snapshot_every=0), store)
    register(c, "w", name="L-1")
    answers = [c.post("/v1/warehouses/w:assign", json={"request_id": f"a{i}", "now_s": 5.0 * i}) for i in range(5)]
    assert all(a.status_code == 200 for a in answers)
    assert store.save_snapshot("w", pickle.dumps(Evil()), generation=store.load("w").generation, length=3)
    restarted, _ = _client(Settings(policy="csgh", deadline_ms=30_000), store)
    summary = restarted.get("/v1/warehouses/w").json()
    assert summary["decisions"] == 5 and "replaying its whole log" in caplog.text


def test_a_rejected_request_rebuilds_from_the_snapshot_and_changes_nothing():
    store = MemoryStore()
    settings = Settings(policy="csgh", deadline_ms=30_000, snapshot_every=EVERY)
    instance = generate("L-1", "hai", 4)
    _shift(settings, store, instance=instance)  # a whole shift, then a service recovers it
    c, service = _client(settings, store)
    before = c.get("/v1/warehouses/snap").json()
    warehouse = service.warehouses["snap"]
    assert warehouse.base is not None and len(warehouse.tail) < EVERY
    bad = {"request_id": "bad", "events": [{"type": "order_book_closed", "t": before["now_s"] + 1}]}
    bad["events"].append({"type": "robot_idle", "t": before["now_s"] + 2, "robot": "nobody", "at": [0, 0]})
    r = c.post("/v1/warehouses/snap/events", json=bad)
    assert r.status_code == 409 and r.json()["error"]["field"] == "events[1].robot", r.json()
    assert c.get("/v1/warehouses/snap").json() == before


def test_snapshots_in_redis_belong_to_their_registration(redis_url):  # noqa: F811
    redis.Redis.from_url(redis_url).flushdb()
    settings = Settings(policy="csgh", deadline_ms=30_000, redis_url=redis_url, snapshot_every=EVERY)
    live, _, _ = _shift(Settings(policy="csgh", deadline_ms=30_000, snapshot_every=0), MemoryStore())
    store = RedisStore(redis_url)
    recovered, _, _ = _shift(settings, store, restart_at=120)
    assert recovered == live
    stored = store.load("snap")
    assert stored.snapshot is not None and stored.log_start >= EVERY
    assert not store.save_snapshot("snap", b"x", generation="another registration", length=1)
    assert not store.save_snapshot("snap", b"x", generation=stored.generation, length=10**6)  # past the log
    c, _ = _client(settings, store)
    register(c, "snap")  # registered again: the old snapshot is not this registration's
    assert store.load("snap").snapshot is None and store.load("snap").log_start == 0


def test_a_process_catching_up_replays_the_tail_without_deciding_again():
    """Two services over one store, taking turns (as two workers behind one socket): each
    decides only what it answers; before, each also decided again what the other had."""
    policies = []

    def factory(instance):
        policies.append(Counted())
        return policies[-1]

    store = MemoryStore()
    settings = Settings(policy="counted-csgh", deadline_ms=30_000, snapshot_every=7)
    services = [build_service(settings, store=store, policy_factory=factory) for _ in range(2)]
    clients = [TestClient(create_app(s)) for s in services]
    register(clients[0], "w", name="L-1")
    answers = [
        clients[i % 2].post("/v1/warehouses/w:assign", json={"request_id": f"a{i}", "now_s": 2.0 * i}).json()
        for i in range(30)
    ]
    assert [a["epoch"] for a in answers] == list(range(1, 31))
    by_warehouse = [s.warehouses["w"].policies.primary for s in services]
    assert [p.decides for p in by_warehouse] == [15, 15]
    alone, _ = _client(Settings(policy="csgh", deadline_ms=30_000, snapshot_every=0))
    register(alone, "w", name="L-1")
    same = [
        alone.post("/v1/warehouses/w:assign", json={"request_id": f"a{i}", "now_s": 2.0 * i}).json() for i in range(30)
    ]
    assert [a["decision"] for a in answers] == [a["decision"] for a in same]
