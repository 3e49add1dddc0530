"""The service under faults: a Redis reply that never comes, a Redis restarted without
persistence, a corrupt log, a re-registered warehouse, a primary that overran its deadline,
and recovery after fallbacks; each case once failed (issue 12)."""

from __future__ import annotations

import hashlib
import socket
import threading

import pytest
import redis
from redis_fixture import redis_url, start_redis  # noqa: F401  (the fixture)
from service_helpers import Driven, LiveService, client, register

from olsf.policies.compose import csgh
from olsf.policies.registry import make_policy
from olsf.service.errors import Unavailable
from olsf.service.remote import RemotePolicy
from olsf.service.server import build_service
from olsf.service.settings import Settings
from olsf.service.state_store import APPEND_SCRIPT, MemoryStore, RedisStore, RequestKey
from olsf.simulator.instances import generate
from olsf.simulator.simulation import Simulation

#: how the commit's script call looks on the wire (EVALSHA names the script by its SHA-1)
COMMIT_CALL = hashlib.sha1(APPEND_SCRIPT.encode()).hexdigest().encode()


class ReplyDropper:
    """A TCP proxy to Redis that can swallow the reply to the next commit (the append
    script's EVALSHA) and cut that connection, as a network that loses a reply does; ``down``
    refuses all."""

    def __init__(self, target_port: int):
        self.target = ("127.0.0.1", target_port)
        self.drop_next_script_reply = threading.Event()
        self.down = threading.Event()
        self.listener = socket.create_server(("127.0.0.1", 0))
        self.port = self.listener.getsockname()[1]
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self):
        while True:
            try:
                conn, _ = self.listener.accept()
            except OSError:
                return
            if self.down.is_set():
                conn.close()
                continue
            upstream = socket.create_connection(self.target)
            state = {"drop": False}
            threading.Thread(target=self._pump_up, args=(conn, upstream, state), daemon=True).start()
            threading.Thread(target=self._pump_down, args=(upstream, conn, state), daemon=True).start()

    def _pump_up(self, client, upstream, state):
        try:
            while data := client.recv(65536):
                if COMMIT_CALL in data and self.drop_next_script_reply.is_set():
                    self.drop_next_script_reply.clear()
                    state["drop"] = True
                upstream.sendall(data)
        except OSError:
            pass

    def _pump_down(self, upstream, client, state):
        try:
            while data := upstream.recv(65536):
                if state["drop"]:  # Redis ran the script; its reply is lost with the connection
                    client.close()
                    upstream.close()
                    return
                client.sendall(data)
        except OSError:
            pass

    def close(self):
        self.listener.close()


def _summary(c, wid):
    return c.get(f"/v1/warehouses/{wid}").json()


def test_a_lost_commit_reply_is_settled_from_the_store(redis_url):  # noqa: F811
    """The commit landed but its reply was lost: the service reads the record back and
    answers 200; memory and store agree, and a retry gets the same answer."""
    redis.Redis.from_url(redis_url).flushdb()
    proxy = ReplyDropper(int(redis_url.rsplit(":", 1)[1].split("/")[0]))
    try:
        store = RedisStore(f"redis://127.0.0.1:{proxy.port}/0", socket_timeout_s=1.0)
        c = client(Settings(policy="csgh", deadline_ms=30_000), store=store)
        register(c, "lost")
        assert c.post("/v1/warehouses/lost:assign", json={"request_id": "a1"}).status_code == 200
        proxy.drop_next_script_reply.set()
        r = c.post("/v1/warehouses/lost:assign", json={"request_id": "a2", "now_s": 1.0})
        assert r.status_code == 200 and not proxy.drop_next_script_reply.is_set()  # the reply was dropped
        assert _summary(c, "lost")["decisions"] == 2 == len(store.load("lost").log)
        assert c.post("/v1/warehouses/lost:assign", json={"request_id": "a2", "now_s": 1.0}).json() == r.json()

        # the store cannot even be asked whether it landed: 503, and the next call asks the store first
        proxy.drop_next_script_reply.set()
        proxy.down.set()
        r = c.post("/v1/warehouses/lost:assign", json={"request_id": "a3", "now_s": 2.0})
        assert r.status_code == 503
        proxy.down.clear()
        after = _summary(c, "lost")
        assert after["decisions"] == len(store.load("lost").log)  # whatever happened, they agree
    finally:
        proxy.close()


def test_a_redis_restart_that_lost_the_data_is_not_served_from_memory(tmp_path):
    proc, url = start_redis(tmp_path)
    port = int(url.rsplit(":", 1)[1].split("/")[0])
    try:
        c = client(Settings(policy="csgh", deadline_ms=30_000, redis_url=url))
        assert c.get("/readyz").json()["durable"] is False  # no AOF: Redis says so, and so do we
        register(c, "shift")
        assert c.post("/v1/warehouses/shift:assign", json={"request_id": "a1"}).status_code == 200
        proc.kill()
        proc.wait()
        proc, _ = start_redis(tmp_path, port)  # the same Redis, empty: no persistence
        r = c.post("/v1/warehouses/shift:assign", json={"request_id": "a2", "now_s": 1.0})
        assert r.status_code == 404 and "register it again" in r.json()["error"]["message"]
        assert c.get("/v1/warehouses/shift").status_code == 404  # not served from memory any more
        assert register(c, "shift", rid="r-2").status_code == 200  # and it can start again
    finally:
        proc.kill()
        proc.wait()
    (tmp_path / "aof").mkdir()
    proc, url = start_redis(tmp_path / "aof", appendonly=True)
    try:
        assert client(Settings(policy="csgh", redis_url=url)).get("/readyz").json()["durable"] is True
    finally:
        proc.kill()
        proc.wait()


def test_request_ids_start_afresh_with_a_new_registration():
    c = client()
    register(c, "w", rid="reg-1")
    first = c.post("/v1/warehouses/w:assign", json={"request_id": "as-1"}).json()
    register(c, "w", rid="reg-2")  # replaced: a new shift
    again = c.post("/v1/warehouses/w:assign", json={"request_id": "as-1"})
    assert again.status_code == 200 and _summary(c, "w")["decisions"] == 1  # decided and applied, not replayed
    assert again.json()["decision"] == first["decision"]  # the same state, the same decision


def test_an_absent_field_and_its_default_are_different_requests():
    c = client()
    register(c, "w")
    assert c.post("/v1/warehouses/w/events", json={"request_id": "e1", "events": []}).status_code == 200
    r = c.post("/v1/warehouses/w:assign", json={"request_id": "a1"})
    assert r.status_code == 200
    r = c.post("/v1/warehouses/w:assign", json={"request_id": "a1", "events": []})
    assert r.status_code == 409 and r.json()["error"]["field"] == "request_id"


def test_a_corrupt_log_entry_takes_out_its_warehouse_only():
    store = MemoryStore()
    c = client(store=store)
    for wid in ("good", "bad"):
        register(c, wid)
        assert c.post(f"/v1/warehouses/{wid}:assign", json={"request_id": "a1"}).status_code == 200
    store.load("bad").log[0]["decision"]["robot_plans"] = "garbage"
    restarted = client(store=store)
    assert restarted.get("/readyz").status_code == 200
    assert _summary(restarted, "good")["decisions"] == 1
    r = restarted.post("/v1/warehouses/bad:assign", json={"request_id": "a2"})
    assert (
        r.status_code == 503
        and "'bad'" in r.json()["error"]["message"]
        and "log entry 0" in r.json()["error"]["message"]
    )
    assert register(restarted, "bad", rid="r-new").status_code == 200  # registering again repairs it


def test_idempotency_records_in_memory_are_bounded_by_size():
    store = MemoryStore(max_record_bytes=5_000)
    c = client(store=store)
    register(c, "w")
    for i in range(30):
        assert c.post("/v1/warehouses/w/events", json={"request_id": f"e{i}", "events": []}).status_code == 200
    assert 0 < store.record_bytes <= 5_000
    generation = store.load("w").generation
    assert store.request("w", RequestKey(generation, "e29")) is not None  # the newest kept,
    assert store.request("w", RequestKey(generation, "e0")) is None  # the oldest dropped first


class LateCsgh:
    """C-SGH that reports a deadline already past: its valid answer comes late."""

    name = "late-csgh"

    def __init__(self):
        self.inner = make_policy("csgh")
        self.calls = 0

    def reset(self, instance, seed):
        self.inner.reset(instance, seed)

    def decide(self, state, deadline=None):
        self.calls += 1
        import time

        decision = self.inner.decide(state)
        while deadline is not None and not deadline.expired():
            time.sleep(0.001)
        return decision


def test_a_late_valid_primary_is_used_not_recomputed():
    late = LateCsgh()
    c = client(Settings(policy="late-csgh", deadline_ms=5), policy_factory=lambda inst: late)
    register(c, "w")
    body = c.post("/v1/warehouses/w:assign", json={"request_id": "a1"}).json()
    assert body["fallback_reason"] is None and body["policy"]["robot"] == "late-csgh"
    assert "fallback" not in body["timing_ms"] and late.calls == 1
    text = c.get("/metrics").text
    assert "olsf_late_decisions_total 1.0" in text and 'olsf_fallbacks_total{reason="deadline"}' not in text


class TimesOutEveryThird:
    """``bq`` run to the end (its memory moves), then a deadline error on about a third of
    the live calls, as a run the watchdog stopped; replay (no deadline) never fails."""

    name = "bq-flaky"

    def __init__(self):
        self.inner = make_policy("bq", system="hai")

    def reset(self, instance, seed):
        self.inner.reset(instance, seed)

    def decide(self, state, deadline=None):
        decision = self.inner.decide(state)
        if deadline is not None and int(state.now * 10) % 3 == 0:  # a function of the state, not of the process
            raise TimeoutError("stopped at its deadline")
        return decision


@pytest.mark.parametrize("restart_at", (40,))
def test_recovery_after_fallbacks_decides_as_the_live_process(restart_at):
    """Replay asks the primary again where it ran before a fallback, so the recovered
    process's next decisions are the uninterrupted one's."""
    pytest.importorskip("onnxruntime")
    instance = generate("L-1", "hai", 3)
    settings = Settings(policy="bq-flaky", deadline_ms=30_000)

    def shift(restart: bool) -> tuple[list, int]:
        store = MemoryStore()
        services = [LiveService(settings, store=store, policy_factory=lambda inst: TimesOutEveryThird())]
        remote = RemotePolicy(services[0].rest_url, "flaky")

        def restart_once(n):
            if restart and n == restart_at:
                services[-1].stop()
                services.append(LiveService(settings, store=store, policy_factory=lambda i: TimesOutEveryThird()))
                remote.switch(services[-1].rest_url)

        driven = Driven(remote, restart_once)
        try:
            summary = Simulation(instance, driven, observer=remote.observe).run()
        finally:
            services[-1].stop()
        got = driven.got
        fallbacks = sum(1 for r in remote.responses if r.get("fallback_reason"))
        return got, summary.z_final, fallbacks

    live, z_live, fallbacks = shift(False)
    recovered, z_recovered, _ = shift(True)
    assert fallbacks >= restart_at // 3 - 1 and len(live) > restart_at + 10
    assert recovered == live and z_recovered == z_live


def test_one_request_id_for_events_then_assign_is_a_conflict_not_a_crash():
    """Found by schemathesis: the same request_id and body on two operations."""
    c = client()
    register(c, "w")
    assert c.post("/v1/warehouses/w/events", json={"request_id": "x", "events": []}).status_code == 200
    r = c.post("/v1/warehouses/w:assign", json={"request_id": "x", "events": []})
    assert r.status_code == 409 and r.json()["error"]["field"] == "request_id"


def test_recovery_is_lazy_per_warehouse_and_health_answers_meanwhile():
    from fastapi.testclient import TestClient

    from olsf.service.rest import create_app
    from olsf.service.server import build_service

    store = MemoryStore()
    c = client(store=store)
    for wid in ("a", "b"):
        register(c, wid)
        c.post(f"/v1/warehouses/{wid}:assign", json={"request_id": "a1"})
    settings = Settings(policy="csgh", deadline_ms=30_000)
    service = build_service(settings, store=store, recover=False)
    assert service.directory.find_stored() == ["a", "b"]  # as recovery finds them, before it rebuilt any
    restarted = TestClient(create_app(service))
    assert restarted.get("/healthz").status_code == 200 and restarted.get("/readyz").status_code == 503
    assert _summary(restarted, "b")["decisions"] == 1 and set(service.warehouses) == {"b"}  # b alone, on demand
    assert service.recover() == 2 and restarted.get("/readyz").status_code == 200
    assert _summary(restarted, "a")["decisions"] == 1


def _store(kind, url, clock=None):
    if kind == "memory":
        return MemoryStore(clock=clock) if clock else MemoryStore()
    redis.Redis.from_url(url).flushdb()
    return RedisStore(url)


@pytest.mark.parametrize("kind", ["memory", "redis"])
def test_request_ids_with_at_signs_do_not_collide_across_registrations(kind, request):
    """``a`` under the registration ``b@c`` and ``a@b`` under ``c`` were one key (``a@b@c``):
    the second assign got the first registration's decision, never applied to this one."""
    url = request.getfixturevalue("redis_url") if kind == "redis" else None
    c = client(store=_store(kind, url))
    register(c, "w", rid="b@c")
    assert c.post("/v1/warehouses/w:assign", json={"request_id": "a"}).status_code == 200
    register(c, "w", rid="c")  # a new shift
    r = c.post("/v1/warehouses/w:assign", json={"request_id": "a@b"})
    assert r.status_code == 200 and r.json()["epoch"] == 1
    assert _summary(c, "w")["decisions"] == 1  # decided and applied here, not replayed


@pytest.mark.parametrize("kind", ["memory", "redis"])
def test_a_registration_id_reused_after_its_record_expired_replays_nothing(kind, request):
    """A registration's record expires before the records of the calls made under it; the
    same registration id again is a new registration, whose calls are new requests."""
    url = request.getfixturevalue("redis_url") if kind == "redis" else None
    now = [0.0]
    store = _store(kind, url, clock=lambda: now[0])
    c = client(store=store)
    register(c, "w", rid="reg")
    now[0] = 50_000.0  # (memory: a day's records; the registration's expires first)
    assert c.post("/v1/warehouses/w:assign", json={"request_id": "a1"}).status_code == 200
    now[0] = 90_000.0
    if kind == "redis":  # the registration's record expired: gone, as Redis drops it
        r = redis.Redis.from_url(url)
        for key in r.keys("olsf:req:w:*"):
            if "replaced" in r.get(key).decode():
                r.delete(key)
    assert register(c, "w", rid="reg").json()["replaced"] is True  # registered anew, not a retry
    again = c.post("/v1/warehouses/w:assign", json={"request_id": "a1"})
    assert again.status_code == 200 and _summary(c, "w")["decisions"] == 1  # decided and applied, not replayed


def test_a_lease_this_process_left_behind_is_taken_over_at_once(redis_url):  # noqa: F811
    """A request whose release never reached Redis (a reset connection) left the lease to
    expire (10 s), and every request for the warehouse waited for it. The lease is this
    process's: its next request takes it over; another process still waits for it."""
    redis.Redis.from_url(redis_url).delete("olsf:wh:held:lease")
    store = RedisStore(redis_url, lease_wait_s=0.5)
    store.lease("held")  # and never released
    lease = store.lease("held")  # the same process: at once, not after the lease's 10 s
    other = RedisStore(redis_url, lease_wait_s=0.2)  # another process
    with pytest.raises(Unavailable, match="held by another service process"):
        other.lease("held")
    store.release("held", lease)
    other.release("held", other.lease("held"))


def test_a_lease_queued_in_a_frozen_redis_does_not_prolong_the_outage(tmp_path):
    """A Redis frozen (SIGSTOP) while a request asked for the lease: the request gave up
    (503), and on resume Redis ran the queued command, holding the warehouse for a lease
    nobody would release (the outage twice the freeze). Now the next request goes through."""
    import signal

    proc, url = start_redis(tmp_path)
    try:
        store = RedisStore(url, socket_timeout_s=0.5, lease_wait_s=1.0)
        c = client(Settings(policy="csgh", deadline_ms=30_000), store=store)
        register(c, "frozen")
        proc.send_signal(signal.SIGSTOP)
        try:
            r = c.post("/v1/warehouses/frozen:assign", json={"request_id": "a1"})
            assert r.status_code == 503  # Redis does not answer: nothing changed
        finally:
            proc.send_signal(signal.SIGCONT)
        r = c.post("/v1/warehouses/frozen:assign", json={"request_id": "a1"})
        assert r.status_code == 200, r.text
        assert _summary(c, "frozen")["decisions"] == 1
    finally:
        proc.kill()
        proc.wait()


@pytest.mark.parametrize("kind", ["memory", "redis"])
def test_a_store_that_lost_the_last_entries_says_data_was_lost(kind, request, caplog):
    """A Redis that restarted without its last writes (AOF fsync'ed once a second) holds a
    shorter log of the same registration: the service took it up silently. Now the request
    is a 409 that says the entries were lost, the log says so too, and the retry is decided
    on the store's state."""
    url = request.getfixturevalue("redis_url") if kind == "redis" else None
    store = _store(kind, url)
    c = client(store=store)
    register(c, "w")
    for i in range(3):
        assert c.post("/v1/warehouses/w:assign", json={"request_id": f"a{i}", "now_s": float(i)}).status_code == 200
    if kind == "redis":
        redis.Redis.from_url(url).rpop("olsf:wh:w:log", 2)
    else:
        del store.load("w").log[1:]
    r = c.post("/v1/warehouses/w:assign", json={"request_id": "a3", "now_s": 3.0})
    assert r.status_code == 409, r.text
    error = r.json()["error"]
    assert error["field"] == "warehouse_id" and "lost" in error["message"] and "2 log entries" in error["message"]
    assert "lost" in caplog.text and "'w'" in caplog.text
    assert _summary(c, "w")["decisions"] == 1  # as the store holds it
    assert c.post("/v1/warehouses/w:assign", json={"request_id": "a3", "now_s": 3.0}).status_code == 200


class CountsItsDecisions:
    """C-SGH that remembers how many decisions it made or replayed: its memory is right when
    that count is the log's."""

    name = "counting"

    def __init__(self):
        self.inner, self.seen = csgh(), 0

    def reset(self, instance, seed):
        self.inner.reset(instance, seed)
        self.seen = 0

    def decide(self, state, deadline=None):
        self.seen += 1
        return self.inner.decide(state, deadline)

    def replay(self, state, decision):
        self.seen += 1
        self.inner.replay(state, decision)


@pytest.mark.parametrize("drop_at", [5, 40])
def test_a_decision_the_store_never_took_is_forgotten_by_the_policies_too(drop_at):
    """An append that failed (the store unreachable, the entry not stored): the warehouse's
    state is rebuilt without it, and the policies that decided it are reloaded from the store
    before the next request, so their memory holds the stored decisions only. The WMS's
    retry then gets the decision an uninterrupted service makes, and every one after."""
    from olsf.service import codec, schemas
    from olsf.service.remote import InProcessPolicy

    class DropsOneAppend(MemoryStore):
        appends = 0

        def append(self, *args, **kw):
            self.appends += 1
            if self.appends == drop_at:
                raise Unavailable("the store went away", "store")
            return super().append(*args, **kw)

    class Retrying(InProcessPolicy):
        def decide(self, state, deadline=None):
            self._calls += 1
            body = {"request_id": f"a{self._calls}", "events": self.outbox.take(), "now_s": state.now}
            request = schemas.AssignRequest.model_validate(body)
            try:
                response = self.service.assign(self.warehouse_id, request)
            except Unavailable:  # the WMS asks again, events and all
                response = self.service.assign(self.warehouse_id, request)
            self.responses.append(response)
            return codec.decision_from_json(response.decision.model_dump(mode="json"))

    def shift(store):
        settings = Settings(policy="counting", deadline_ms=30_000, snapshot_every=0)
        service = build_service(settings, store=store, policy_factory=lambda instance: CountsItsDecisions())
        wms = Retrying(service)
        Simulation(generate("L-1", "hai", 0), wms, observer=wms.observe).run()
        stored = sum(1 for entry in store.load("w").log if entry.get("decision") is not None)
        assert service.warehouses["w"].policies.primary.seen == stored == len(wms.responses)
        return [r.decision for r in wms.responses]

    flaky = DropsOneAppend()
    decisions = shift(flaky)
    assert flaky.appends > drop_at  # the drop happened, mid-shift
    assert decisions == shift(MemoryStore())
