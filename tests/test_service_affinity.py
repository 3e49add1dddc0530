"""Warehouse affinity (``--workers N``, service/ownership.py): one process owns a warehouse
and decides for it whichever process a request reaches; its policies never replay to catch
up. A drained owner hands over at once with nothing to replay; a killed one is taken over
after its owner lease, by a replay of the store's log (the one case): in each case the
shift's decisions are the single-process ones, none lost, none given twice. gRPC calls are
forwarded to the owner as REST requests are, and a process that starts rebuilds only the
warehouses no live process owns.

Each "process" here is a service as ``olsf serve`` builds it, with its own Redis store (and
so its own token), the owner proxy and its loopback socket, its gRPC server, in this test
process, so that the calls of each one's policies can be counted.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import grpc
import httpx
import pytest
import redis
import uvicorn
from redis_fixture import redis_url  # noqa: F401  (the fixture)
from service_helpers import Driven, Recording, free_port
from waiting import wait_until

from olsf.policies.registry import make_policy
from olsf.service.grpc_server import start_grpc
from olsf.service.ownership import Owner, OwnerLeases, handover, warehouse_of
from olsf.service.remote import RemotePolicy
from olsf.service.rest import create_app
from olsf.service.server import (
    api_key,
    bind_socket,
    build_service,
    build_store,
    owned_app,
    recover_warehouses,
    serve_rest,
)
from olsf.service.settings import Settings
from olsf.service.state_store import RedisStore
from olsf.simulator import instance_io
from olsf.simulator.budget import Deadline
from olsf.simulator.domain import Decision, Instance
from olsf.simulator.instances import generate
from olsf.simulator.simulation import Simulation
from olsf.simulator.state import WarehouseState
from olsf.v1 import decision_pb2 as pb
from olsf.v1 import decision_pb2_grpc as pb_grpc

ROOT = Path(__file__).resolve().parents[1]


@dataclass
class Calls:
    """What one process's primary policies were asked: decisions to answer a request (with
    a deadline), decisions to catch up on a log (a replay: no deadline), policies built."""

    decided: int = 0
    replayed: int = 0
    built: int = 0


class Counting:
    """C-SGH, counting its calls; it cannot replay (no ``replay``), so a catch-up shows as a
    ``decide`` without a deadline, and it can be snapshotted (``memory``/``restore``)."""

    def __init__(self, calls: Calls) -> None:
        self.inner = make_policy("csgh")
        self.name = self.inner.name
        self.calls = calls
        calls.built += 1

    def reset(self, instance: Instance, seed: int) -> None:
        self.inner.reset(instance, seed)

    def decide(self, state: WarehouseState, deadline: Deadline | None = None) -> Decision:
        if deadline is None:
            self.calls.replayed += 1
        else:
            self.calls.decided += 1
        return self.inner.decide(state, deadline)

    def memory(self) -> object:
        return self.inner.memory()

    def restore(self, memory: object) -> None:
        self.inner.restore(memory)


class Worker:
    """One service process of ``olsf serve --workers N``, in this test process, built in
    ``serve``'s order: its loopback sockets (REST and gRPC) first, then its recovery."""

    def __init__(self, settings: Settings) -> None:
        self.calls = Calls()
        self.store = build_store(settings)
        assert isinstance(self.store, RedisStore)
        self.service = build_service(
            settings, store=self.store, policy_factory=lambda _: Counting(self.calls), recover=False
        )
        key = api_key(settings)
        self.app, link = owned_app(create_app(self.service, key), self.service, settings)
        assert link is not None
        self.grpc_server, grpc_port = start_grpc(self.service, "127.0.0.1", 0, api_key=key)
        self.grpc_url = f"grpc://127.0.0.1:{grpc_port}"
        public = bind_socket("127.0.0.1", 0)
        self.rest_url = f"http://127.0.0.1:{public.getsockname()[1]}"
        self._server = uvicorn.Server(uvicorn.Config(self.app, log_level="warning", access_log=False))
        self._thread = threading.Thread(
            target=lambda: asyncio.run(serve_rest(self._server, [public], link)), daemon=True
        )
        self._thread.start()
        wait_until(lambda: self._server.started, "the REST server starts", alive=self._thread.is_alive, poll_s=0.01)
        self.recovered = recover_warehouses(self.service)

    @property
    def token(self) -> str:
        return self.owners.token

    @property
    def owners(self) -> OwnerLeases:
        assert self.store.owners is not None
        return self.store.owners

    def _stop(self) -> None:
        self._server.should_exit = True
        self._thread.join(timeout=10)
        self.grpc_server.stop(grace=0).wait()

    def drain(self) -> list[str]:
        """SIGTERM: stop taking requests, then hand the warehouses over (as ``serve`` does)."""
        self._stop()
        return handover(self.service, self.owners)

    def kill(self) -> None:
        """kill -9: it stops answering and renewing, and releases nothing."""
        self.owners.abandon()
        self._stop()


def _settings(url: str, api_key: str | None = None) -> Settings:
    return Settings(policy="csgh", redis_url=url, deadline_ms=30_000, owner_lease_s=0.5, api_key=api_key)


@pytest.fixture
def two(redis_url):  # noqa: F811
    redis.Redis.from_url(redis_url).flushdb()
    a, b = Worker(_settings(redis_url)), Worker(_settings(redis_url))
    yield a, b
    for w in (a, b):
        w.owners.abandon()
        w._stop()


def _reference(instance: Instance) -> tuple[list[Decision], float]:
    local = Recording(make_policy("csgh"))
    return local.decisions, Simulation(instance, local).run().z_final


def test_the_owner_decides_every_request_and_never_catches_up(two):
    """Requests alternate between the processes (as the kernel spreads connections): the one
    that took the registration decides every one, the other forwards, and nobody replays."""
    a, b = two
    instance = generate("L-1", "hai", 5)
    decisions, z_final = _reference(instance)
    remote = RemotePolicy(a.rest_url, "aff")  # registered through a: a owns it
    driven = Driven(remote, lambda n: remote.switch((a, b)[n % 2].rest_url))
    summary = Simulation(instance, driven, observer=remote.observe).run()
    assert driven.got == decisions and summary.z_final == z_final
    assert a.owners.owned() == ["aff"] and b.owners.owned() == []
    assert a.calls.replayed == 0 and a.calls.decided >= len(decisions)
    assert b.calls == Calls()  # b never built the warehouse, so never decided nor replayed for it
    assert b.app.forwarded >= len(decisions) // 2 and a.app.forwarded == 0
    assert b.app.served_for_owner == 0
    with httpx.Client() as c:  # a read through the other process is the owner's answer
        assert c.get(f"{b.rest_url}/v1/warehouses/aff").json()["decisions"] == len(decisions)


def test_an_owner_on_another_host_is_not_forwarded_to(two):
    """Its loopback address is good on its own host only: a request for its warehouse is
    served here, by the safe path, and the owner keeps the warehouse."""
    a, b = two
    a.owners.host = "elsewhere"  # (claimed from here on with that name)
    body = {"request_id": "reg", "instance": instance_io.to_json(generate("S-2", "hai", 0)), "order_book_closed": True}
    with httpx.Client(timeout=60) as c:
        assert c.put(f"{a.rest_url}/v1/warehouses/far", json=body).status_code == 200
        assert c.post(f"{b.rest_url}/v1/warehouses/far:assign", json={"request_id": "x1"}).json()["epoch"] == 1
    assert b.app.forwarded == 0 and b.calls.built == 1 and b.calls.decided == 1
    assert a.owners.owned() == ["far"] and b.owners.owned() == []


def test_a_drained_owner_hands_over_at_once_with_nothing_to_replay(two):
    """Drained mid-shift: its leases are released after a snapshot at the log's end, so the
    other process owns the warehouse from its next request and starts from the snapshot."""
    a, b = two
    instance = generate("L-1", "hai", 5)
    decisions, z_final = _reference(instance)
    remote = RemotePolicy(a.rest_url, "drain")
    released: list[list[str]] = []

    def before(n: int) -> None:
        if n == 20:
            released.append(a.drain())
            remote.switch(b.rest_url)
        elif n < 20:
            remote.switch((a, b)[n % 2].rest_url)

    driven = Driven(remote, before)
    summary = Simulation(instance, driven, observer=remote.observe).run()
    assert released == [["drain"]]
    assert driven.got == decisions and summary.z_final == z_final  # none lost, none twice
    assert b.owners.owned() == ["drain"]
    assert a.calls.replayed == 0 and b.calls.replayed == 0  # b restored the snapshot: no decision again
    assert b.calls.decided >= len(decisions) - 20


def _wait_for_lease_to_run_out(url: str, killed: Worker, wid: str) -> None:
    r = redis.Redis.from_url(url)

    def run_out() -> bool:
        held = r.get(killed.owners.key(wid))
        return held is None or Owner.parse(held.decode()).token != killed.token

    wait_until(run_out, "the killed owner's lease runs out")


def test_a_killed_owner_is_taken_over_after_its_lease_by_one_replay(two, redis_url):  # noqa: F811
    """Killed mid-shift (no release): until its lease runs out the other process serves the
    warehouse by the safe path (the store lease, the checked append), then owns it; the
    log the killed owner wrote is replayed once, there, and never by the owner."""
    a, b = two
    instance = generate("L-1", "hai", 5)
    decisions, z_final = _reference(instance)
    remote = RemotePolicy(a.rest_url, "kill")

    def before(n: int) -> None:
        if n == 20:
            a.kill()
            remote.switch(b.rest_url)
        elif n < 20:
            remote.switch((a, b)[n % 2].rest_url)
        elif n == 30:
            _wait_for_lease_to_run_out(redis_url, a, "kill")

    driven = Driven(remote, before)
    summary = Simulation(instance, driven, observer=remote.observe).run()
    assert driven.got == decisions and summary.z_final == z_final  # none lost, none twice
    assert b.owners.owned() == ["kill"]  # taken once a's lease ran out
    assert a.calls.replayed == 0
    assert b.calls.replayed == 20  # what a decided, once (b decided every entry after it)


def test_a_request_the_killed_owner_answered_is_answered_the_same_by_its_successor(two, redis_url):  # noqa: F811
    """The WMS sent an assign, the owner decided it, and the WMS retries it (the answer
    was lost) through another process after the owner was killed: the first answer, and
    no second decision."""
    a, b = two
    body = {"request_id": "reg", "instance": instance_io.to_json(generate("S-2", "hai", 0)), "order_book_closed": True}
    with httpx.Client(timeout=60) as c:
        assert c.put(f"{a.rest_url}/v1/warehouses/retry", json=body).status_code == 200
        first = c.post(f"{b.rest_url}/v1/warehouses/retry:assign", json={"request_id": "x1"})
        assert first.status_code == 200 and b.app.forwarded == 1  # decided by a, its owner
        a.kill()
        _wait_for_lease_to_run_out(redis_url, a, "retry")
        again = c.post(f"{b.rest_url}/v1/warehouses/retry:assign", json={"request_id": "x1"})
        assert again.status_code == 200 and again.json() == first.json()
        assert b.owners.owned() == ["retry"]
        summary = c.get(f"{b.rest_url}/v1/warehouses/retry").json()
        assert summary["decisions"] == 1
        after = c.post(f"{b.rest_url}/v1/warehouses/retry:assign", json={"request_id": "x2"}).json()
        assert after["epoch"] == 2
    assert b.calls.replayed == 1 and a.calls.replayed == 0  # a's one decision, remembered by b once


def test_owner_leases_claim_renew_release(redis_url):  # noqa: F811
    """The lease's rules, on their own: the first claim owns, a second process sees the
    owner and its address; a release hands over at once; a lease another process took
    while this one was frozen is forgotten at the next renewal."""
    r = redis.Redis.from_url(redis_url)
    r.flushdb()
    errors = (redis.RedisError, OSError)
    one = OwnerLeases(r, prefix="t:", token="one", lease_s=30, errors=errors)
    two_ = OwnerLeases(r, prefix="t:", token="two", lease_s=30, errors=errors)
    one.address, host = "http://127.0.0.1:1", socket.gethostname()
    assert one.claim("w") == Owner("one", host, "http://127.0.0.1:1") and one.mine("w")
    assert two_.claim("w") == Owner("one", host, "http://127.0.0.1:1") and not two_.mine("w")
    assert two_.claim("v") == Owner("two", host, None)  # no address: served wherever it arrives
    assert one.release_all() == ["w"] and not one.mine("w")
    assert one.claim("x") == Owner("one", host, None)  # drained: takes nothing more
    assert r.get(one.key("x")) is None
    assert two_.claim("w") == Owner("two", host, None) and two_.owned() == ["v", "w"]
    r.set(two_.key("v"), "three elsewhere -")  # as if two was frozen past its lease and three took v
    two_.renew()
    assert two_.owned() == ["w"]
    assert warehouse_of("/v1/warehouses/w1:assign") == "w1" and warehouse_of("/v1/warehouses/w1/view") == "w1"
    assert warehouse_of("/v1/warehouses/w1") == "w1" and warehouse_of("/healthz") is None


def _listener_pid(pids: list[int], port: int) -> int:
    """Which of ``pids`` listens on loopback ``port`` (from /proc: the socket's inode)."""
    inodes = set()
    for line in Path("/proc/net/tcp").read_text().splitlines()[1:]:
        fields = line.split()
        if fields[1].endswith(f":{port:04X}") and fields[3] == "0A":  # LISTEN
            inodes.add(fields[9])
    for pid in pids:
        for fd in Path(f"/proc/{pid}/fd").iterdir():
            with contextlib.suppress(OSError):
                if os.readlink(fd).removeprefix("socket:[").removesuffix("]") in inodes:
                    return pid
    raise AssertionError(f"nobody listens on {port}")


def _workers(pid: int) -> list[int]:
    out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True, check=False).stdout
    return sorted(int(p) for p in out.split())


def test_serve_goes_on_when_the_owner_worker_is_killed(redis_url):  # noqa: F811
    """``olsf serve --workers 2``, the worker that owns a warehouse killed with SIGKILL
    between two assigns: every later assign through the shared port succeeds, the epochs go
    on one by one (none lost, none twice), the other worker owns the warehouse once the
    lease ran out, and the supervisor has started a new worker in the killed one's place."""
    r = redis.Redis.from_url(redis_url)
    r.flushdb()
    port = free_port()
    env = dict(os.environ, PYTHONPATH=str(ROOT), OLSF_LOG_LEVEL="warning", OLSF_OWNER_LEASE_S="1")
    server = subprocess.Popen(
        [sys.executable, "-m", "olsf.cli", "serve", "--workers", "2", "--redis-url", redis_url]
        + ["--port", str(port), "--grpc-port", "0", "--policy", "csgh"],
        cwd=ROOT,
        env=env,
        stderr=subprocess.PIPE,
        text=True,
    )
    url = f"http://127.0.0.1:{port}"
    body = {"request_id": "reg", "instance": instance_io.to_json(generate("S-2", "hai", 0)), "order_book_closed": True}

    def assign(k: int) -> dict:
        # a connection each: the kernel picks the worker. One it handed to the killed worker
        # as it died is reset; a WMS sends the request again with its request_id, as here
        # (the same id: decided at most once)
        for _ in range(5):
            try:
                with httpx.Client(timeout=60) as c:
                    response = c.post(f"{url}/v1/warehouses/k:assign", json={"request_id": f"a{k}"})
                break
            except httpx.TransportError:
                time.sleep(0.2)
        assert response.status_code == 200, response.text
        return response.json()

    try:
        serving = lambda: server.poll() is None
        wait_until(lambda: len(_workers(server.pid)) == 2 and _ready(url), "olsf serve starts", alive=serving)
        ready = time.monotonic()  # both workers run since before this
        assert httpx.put(f"{url}/v1/warehouses/k", json=body, timeout=60).status_code == 200
        epochs = [assign(k)["epoch"] for k in range(5)]
        owner = Owner.parse(r.get("olsf:wh:k:owner").decode())
        workers = _workers(server.pid)
        killed = _listener_pid(workers, int(owner.address.rsplit(":", 1)[1]))
        # past RESPAWN_AFTER_S of the worker's own age (a loaded machine starts workers late):
        # a kill, not a crash at start, which stops the service
        time.sleep(max(0.0, ready + 11 - time.monotonic()))
        os.kill(killed, signal.SIGKILL)
        epochs += [assign(k)["epoch"] for k in range(5, 15)]

        def run_out() -> bool:
            held = r.get("olsf:wh:k:owner")
            return held is None or Owner.parse(held.decode()).token != owner.token

        wait_until(run_out, "the killed owner's lease runs out", alive=serving)
        epochs.append(assign(15)["epoch"])
        assert epochs == list(range(1, 17))
        assert Owner.parse(r.get("olsf:wh:k:owner").decode()).token != owner.token
        wait_until(lambda: len(_workers(server.pid)) == 2, "the killed worker is started again", alive=serving)
        assert killed not in _workers(server.pid)
    finally:
        server.send_signal(signal.SIGTERM)
        _, err = server.communicate(timeout=60)
    assert server.returncode == 0 and "starting it again" in err, err


def _ready(url: str) -> bool:
    try:
        return httpx.get(f"{url}/readyz", timeout=5).status_code == 200
    except httpx.HTTPError:
        return False


def test_grpc_calls_reaching_either_process_are_decided_by_the_owner(redis_url):  # noqa: F811
    """A shift over gRPC whose calls alternate between the two processes' ports: the owner
    decides every one (the other forwards the call with its API key), the decisions are the
    single-process ones, and the other never builds the warehouse. The owner's errors come
    back as it gave them: code, message and trailing metadata."""
    redis.Redis.from_url(redis_url).flushdb()
    settings = _settings(redis_url, api_key="k")
    a, b = Worker(settings), Worker(settings)
    try:
        instance = generate("L-1", "hai", 5)
        decisions, z_final = _reference(instance)
        remote = RemotePolicy(a.grpc_url, "g", api_key="k")  # registered through a: a owns it
        driven = Driven(remote, lambda n: remote.switch((a, b)[n % 2].grpc_url))
        summary = Simulation(instance, driven, observer=remote.observe).run()
        assert driven.got == decisions and summary.z_final == z_final
        assert a.owners.owned() == ["g"] and b.owners.owned() == []
        assert a.calls.replayed == 0 and a.calls.decided >= len(decisions)
        assert b.calls == Calls()  # b never built the warehouse, so never decided nor replayed for it
        with grpc.insecure_channel(b.grpc_url.removeprefix("grpc://")) as channel:
            stub = pb_grpc.DecisionServiceStub(channel)
            assert stub.GetWarehouse(pb.GetWarehouseRequest(warehouse_id="g")).decisions == len(decisions)
            key = (("x-api-key", "k"),)
            stub.Assign(pb.AssignRequest(warehouse_id="g", request_id="once"), metadata=key)
            with pytest.raises(grpc.RpcError) as reused:  # the same request_id, another body: the owner's 409
                stub.Assign(pb.AssignRequest(warehouse_id="g", request_id="once", now_s=1e6), metadata=key)
            with pytest.raises(grpc.RpcError) as keyless:  # refused here, before the message is parsed
                stub.Assign(pb.AssignRequest(warehouse_id="g", request_id="nokey"))
        assert reused.value.code() == grpc.StatusCode.FAILED_PRECONDITION
        assert ("olsf-field", "request_id") in reused.value.trailing_metadata()
        assert "request_id" in reused.value.details()
        assert keyless.value.code() == grpc.StatusCode.UNAUTHENTICATED
        assert b.calls == Calls() and a.calls.decided >= len(decisions) + 1
    finally:
        for w in (a, b):
            w.owners.abandon()
            w._stop()


def test_a_starting_process_rebuilds_only_the_warehouses_no_live_process_owns(two, redis_url):  # noqa: F811
    """A third process starts beside two live ones: it rebuilds (and takes) the warehouse
    whose owner drained, not the one a live owner holds; that one it takes over only once
    its owner was killed and the lease ran out, rebuilding it then."""
    a, b = two
    body = {"request_id": "reg", "instance": instance_io.to_json(generate("S-2", "hai", 0)), "order_book_closed": True}
    with httpx.Client(timeout=60) as c:
        assert c.put(f"{a.rest_url}/v1/warehouses/held", json=body).status_code == 200
        assert c.put(f"{b.rest_url}/v1/warehouses/left", json=body).status_code == 200
        assert c.post(f"{a.rest_url}/v1/warehouses/held:assign", json={"request_id": "x1"}).json()["epoch"] == 1
    assert b.drain() == ["left"]
    started = Worker(_settings(redis_url))
    try:
        assert started.recovered == 1 and started.calls.built == 1  # "left" only
        assert started.owners.owned() == ["left"] and sorted(started.service.warehouses) == ["left"]
        assert a.owners.owned() == ["held"]
        a.kill()
        _wait_for_lease_to_run_out(redis_url, a, "held")
        with httpx.Client(timeout=60) as c:
            answer = c.post(f"{started.rest_url}/v1/warehouses/held:assign", json={"request_id": "x2"}).json()
        assert answer["epoch"] == 2
        assert started.owners.owned() == ["held", "left"] and started.calls.built == 2
        assert started.calls.replayed == 1  # a's one decision, remembered once
    finally:
        started.owners.abandon()
        started._stop()
