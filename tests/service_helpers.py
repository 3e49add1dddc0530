"""Test helpers for the decision service.

An in-process REST client, and a live service on loopback ports (REST and gRPC).
"""

from __future__ import annotations

import asyncio
import contextlib
import socket
import threading

import uvicorn
from fastapi.testclient import TestClient
from waiting import wait_until

from olsf.service.grpc_server import start_grpc
from olsf.service.ownership import handover
from olsf.service.rest import create_app
from olsf.service.server import build_service
from olsf.service.settings import Settings
from olsf.simulator import instance_io
from olsf.simulator.instances import generate


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def free_ports_in_a_row(n: int) -> int:
    """The first of ``n`` consecutive free ports (``--workers n`` serves gRPC on port + i):
    each bound at once, so that none is another's at the time."""
    for _ in range(100):
        first = free_port()
        held = []
        try:
            for port in range(first, first + n):
                s = socket.socket()
                held.append(s)
                s.bind(("127.0.0.1", port))
            return first
        except OSError:
            continue
        finally:
            for s in held:
                s.close()
    raise RuntimeError(f"no {n} consecutive free ports")


class LiveService:
    def __init__(self, settings: Settings, *, policy_factory=None, store=None):
        self.service = build_service(settings, store=store, policy_factory=policy_factory)
        key = settings.api_key.get_secret_value() if settings.api_key else None
        self.grpc_server, grpc_port = start_grpc(self.service, "127.0.0.1", 0, api_key=key)
        port = free_port()
        config = uvicorn.Config(
            create_app(self.service, key), host="127.0.0.1", port=port, log_level="warning", access_log=False
        )
        self._server = uvicorn.Server(config)
        self._thread = threading.Thread(target=lambda: asyncio.run(self._server.serve()), daemon=True)
        self._thread.start()
        wait_until(lambda: self._server.started, "the REST server starts", alive=self._thread.is_alive, poll_s=0.01)
        self.rest_url = f"http://127.0.0.1:{port}"
        self.grpc_url = f"grpc://127.0.0.1:{grpc_port}"

    def stop(self) -> None:
        """As ``olsf serve`` stops: its warehouses handed over (service/ownership.py), so that
        a service started next on the same Redis owns and recovers them at once."""
        self._server.should_exit = True
        self._thread.join(timeout=10)
        self.grpc_server.stop(grace=0).wait()
        if self.service.store.owners is not None:
            handover(self.service, self.service.store.owners)


@contextlib.contextmanager
def live_service(settings: Settings | None = None, **kw):
    service = LiveService(settings or Settings(policy="csgh"), **kw)
    try:
        yield service
    finally:
        service.stop()


def client(settings: Settings | None = None, **kw) -> TestClient:
    """The REST app in-process (no socket), csgh deciding unless ``settings`` say otherwise."""
    settings = settings or Settings(policy="csgh", deadline_ms=30_000)
    key = settings.api_key.get_secret_value() if settings.api_key else None
    return TestClient(create_app(build_service(settings, **kw), key))


def instance_json(name="S-1", system="hai", seed=0, orders=True) -> dict:
    data = instance_io.to_json(generate(name, system, seed))
    if not orders:
        data["orders"] = []
    return data


def register(c, wid="w1", rid="r-reg", **kw):
    return c.put(
        f"/v1/warehouses/{wid}", json={"request_id": rid, "instance": instance_json(**kw), "order_book_closed": True}
    )


class Recording:
    """A policy that passes every call to ``inner`` and keeps the decisions it returned."""

    def __init__(self, inner):
        self.inner, self.name, self.decisions = inner, inner.name, []

    def reset(self, instance, seed):
        self.inner.reset(instance, seed)

    def decide(self, state, deadline=None):
        self.decisions.append(self.inner.decide(state, deadline))
        return self.decisions[-1]


class Driven:
    """A simulator policy that asks ``remote`` (a RemotePolicy) for every decision, calling
    ``before(n)`` first (n: decisions so far): for tests that restart or switch services
    mid-shift. ``got`` keeps the decisions."""

    name = "remote"

    def __init__(self, remote, before=lambda n: None):
        self.remote, self.before, self.got = remote, before, []

    def reset(self, instance, seed):
        self.remote.reset(instance, seed)

    def decide(self, state, deadline=None):
        self.before(len(self.got))
        self.got.append(self.remote.decide(state))
        return self.got[-1]
