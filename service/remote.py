"""The simulator as the WMS of a running decision service: ``olsf simulate --policy remote --url URL``.

:class:`RemotePolicy` is one more implementation of the policy interface. The simulation
hands it every WMS event as it happens (``Simulation(observer=...)``); at each decision
epoch it sends the events since its last call with an assign request and returns the
service's decision. It registers the instance without its orders (they arrive as events,
as they would from a real WMS) and closes the order book after the last one.

``http://host:port`` speaks REST, ``grpc://host:port`` gRPC. A failed call is retried with
the same request_id, so a retry never applies anything twice.
"""

from __future__ import annotations

import contextlib
import dataclasses
import http.client
import json
import re
import time
import uuid
from pathlib import Path
from typing import TYPE_CHECKING, Any
from urllib.parse import urlparse

from olsf.service import codec, schemas
from olsf.service.fallback import FALLBACK
from olsf.simulator import events as ev
from olsf.simulator import instance_io
from olsf.simulator.budget import Deadline
from olsf.simulator.domain import Decision, Instance
from olsf.simulator.simulation import Simulation
from olsf.simulator.state import WarehouseState
from olsf.simulator.summary import Summary

if TYPE_CHECKING:
    from olsf.service.decision_service import DecisionService

RETRIES = 3


class RemoteError(RuntimeError):
    """The service answered with an error, or could not be reached."""


class _Rest:
    """REST over the standard library's HTTP/1.1 client: one kept-alive connection, no extra dependency."""

    def __init__(self, base: str, api_key: str | None, timeout_s: float):
        parsed = urlparse(base)
        self._https = parsed.scheme == "https"
        self._netloc = parsed.netloc
        self._timeout_s = timeout_s
        self._headers = {"content-type": "application/json", **({"x-api-key": api_key} if api_key else {})}
        self._conn: http.client.HTTPConnection | None = None

    def _connection(self):
        if self._conn is None:
            cls = http.client.HTTPSConnection if self._https else http.client.HTTPConnection
            self._conn = cls(self._netloc, timeout=self._timeout_s)
        return self._conn

    def _send(self, method: str, path: str, body: dict[str, Any]) -> dict[str, Any]:
        payload = json.dumps(body, separators=(",", ":")).encode()
        for attempt in range(RETRIES):
            try:
                conn = self._connection()
                conn.request(method, path, body=payload, headers=self._headers)
                response = conn.getresponse()
                status, raw = response.status, response.read()
            except (OSError, http.client.HTTPException) as exc:
                self.close()
                if attempt == RETRIES - 1:
                    raise RemoteError(f"{method} {path}: {exc}") from None
                time.sleep(0.05 * 2**attempt)
                continue
            if status >= 400:
                try:
                    error = json.loads(raw)["error"]
                    detail = f"{error['code']}: {error['message']}"
                except (ValueError, KeyError, TypeError):
                    detail = raw[:500].decode(errors="replace")
                raise RemoteError(f"{method} {path}: HTTP {status} {detail}")
            return json.loads(raw)
        raise AssertionError("unreachable: the last attempt returns or raises")

    def register(self, wid: str, body: dict[str, Any]) -> str:
        """Register the warehouse; the policy deciding for it."""
        return self._send("PUT", f"/v1/warehouses/{wid}", body)["summary"]["policy"]

    def assign(self, wid: str, body: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
        out = self._send("POST", f"/v1/warehouses/{wid}:assign", body)
        return out["decision"], out

    def close(self) -> None:
        if self._conn is not None:
            self._conn.close()
            self._conn = None


class _Grpc:
    def __init__(self, target: str, api_key: str | None, timeout_s: float):
        import grpc

        from olsf.v1 import decision_pb2_grpc

        self._grpc = grpc
        self._channel = grpc.insecure_channel(target)
        self._stub = decision_pb2_grpc.DecisionServiceStub(self._channel)
        self._metadata = (("x-api-key", api_key),) if api_key else ()
        self._timeout_s = timeout_s

    def _send(self, rpc, message):
        grpc = self._grpc
        for attempt in range(RETRIES):
            try:
                return rpc(message, timeout=self._timeout_s, metadata=self._metadata)
            except grpc.RpcError as exc:
                if exc.code() != grpc.StatusCode.UNAVAILABLE or attempt == RETRIES - 1:
                    raise RemoteError(f"{exc.code().name}: {exc.details()}") from None
                time.sleep(0.05 * 2**attempt)

    def register(self, wid: str, body: dict[str, Any]) -> str:
        from olsf.service.protos import instance_message
        from olsf.v1 import decision_pb2 as pb

        message = pb.RegisterWarehouseRequest(
            warehouse_id=wid,
            request_id=body["request_id"],
            instance=instance_message(body["instance"]),
            order_book_closed=body["order_book_closed"],
        )
        return self._send(self._stub.RegisterWarehouse, message).summary.policy

    def assign(self, wid: str, body: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
        from olsf.service.protos import decision_json, event_message, to_dict
        from olsf.v1 import decision_pb2 as pb

        message = pb.AssignRequest(
            warehouse_id=wid, request_id=body["request_id"], events=[event_message(e) for e in body["events"]]
        )
        if body.get("now_s") is not None:
            message.now_s = body["now_s"]
        response = self._send(self._stub.Assign, message)
        return decision_json(response), to_dict(response)

    def close(self) -> None:
        self._channel.close()


def connect(url: str, api_key: str | None = None, timeout_s: float = 30.0):
    parsed = urlparse(url)
    if parsed.scheme in ("http", "https") and parsed.netloc:
        return _Rest(url.rstrip("/"), api_key, timeout_s)
    if parsed.scheme == "grpc" and parsed.netloc:
        return _Grpc(parsed.netloc, api_key, timeout_s)
    raise ValueError(f"--url {url!r}: give http://HOST:PORT (REST) or grpc://HOST:PORT (gRPC)")


class WmsOutbox:
    """The simulator as a WMS: the instance registered without its orders (they arrive as
    events, the order book closed after the last: the simulator says when), the events
    since the last call as JSON."""

    def __init__(self, instance: Instance):
        self.events: list[dict[str, Any]] = []
        self.instance = instance

    def registration(self, request_id: str) -> dict[str, Any]:
        bare = instance_io.to_json(dataclasses.replace(self.instance, orders=()))
        return {"request_id": request_id, "instance": bare, "order_book_closed": False}

    def observe(self, event: ev.WmsEvent) -> None:
        self.events.append(codec.event_to_json(event))

    def take(self) -> list[dict[str, Any]]:
        """The events since the last take."""
        events, self.events = self.events, []
        return events


class _WmsSide:
    """What both service-driving policies keep: the outbox of WMS events, made at ``reset``
    (where the warehouse is registered) and fed by the simulator's observer."""

    _outbox: WmsOutbox | None = None

    @property
    def outbox(self) -> WmsOutbox:
        if self._outbox is None:
            raise RuntimeError(f"the {type(self).__name__} registers its warehouse at reset(), before any event")
        return self._outbox

    def observe(self, event: ev.WmsEvent) -> None:
        self.outbox.observe(event)


class RemotePolicy(_WmsSide):
    name = "remote"

    def __init__(self, url: str, warehouse_id: str, *, api_key: str | None = None):
        self._api_key = api_key
        self._client = connect(url, api_key)
        self.warehouse_id = warehouse_id
        self._run = uuid.uuid4().hex[:12]
        self._calls = 0
        self.responses: list[dict[str, Any]] = []  # every assign response, for figures (fallbacks, timing)
        self.deciding = ""  # the policy the service decides with for the warehouse (from its registration)

    def _request_id(self) -> str:
        self._calls += 1
        return f"{self._run}-{self._calls}"

    def reset(self, instance: Instance, seed: int) -> None:
        self._outbox = WmsOutbox(instance)
        self.deciding = self._client.register(self.warehouse_id, self._outbox.registration(self._request_id()))

    def decide(self, state: WarehouseState, deadline: Deadline | None = None) -> Decision:
        events = self.outbox.events  # taken only once the service has them
        body = {"request_id": self._request_id(), "events": events, "now_s": state.now}
        decision, response = self._client.assign(self.warehouse_id, body)
        self.outbox.take()
        self.responses.append(response)
        return codec.decision_from_json(decision)

    def switch(self, url: str) -> None:
        """Go on with another instance of the service (one restarted on the same store)."""
        self._client.close()
        self._client = connect(url, self._api_key)

    def close(self) -> None:
        self._client.close()


class InProcessPolicy(_WmsSide):
    """The simulator as the WMS of a decision service in this process: the calls REST and
    gRPC make, without a transport (the decision function's own figures, in benchmarks and
    tests). ``responses``: every assign's response."""

    name = "in-process"

    def __init__(self, service: DecisionService, warehouse_id: str = "w"):
        self.service, self.warehouse_id = service, warehouse_id
        self.responses: list[schemas.AssignResponse] = []
        self._calls = 0

    def reset(self, instance: Instance, seed: int) -> None:
        self._outbox, self._calls = WmsOutbox(instance), 0
        registration = schemas.RegisterRequest.model_validate(self._outbox.registration("reg"))
        self.service.register(self.warehouse_id, registration)

    def decide(self, state: WarehouseState, deadline: Deadline | None = None) -> Decision:
        self._calls += 1
        body = {"request_id": f"a{self._calls}", "events": self.outbox.take(), "now_s": state.now}
        response = self.service.assign(self.warehouse_id, schemas.AssignRequest.model_validate(body))
        self.responses.append(response)
        return codec.decision_from_json(response.decision.model_dump(mode="json"))


@dataclasses.dataclass(frozen=True, slots=True)
class RemoteRun:
    """One episode with a service deciding: the simulator's summary and what the service did."""

    summary: Summary
    policy: str
    """``remote:`` and the robot-stage policies that answered, sorted and joined by commas."""
    fallbacks: int
    """Decisions the service's fallback answered."""
    warehouse_id: str
    """The warehouse the episode was registered as."""

    def as_dict(self) -> dict[str, Any]:
        """The JSON form (``olsf simulate --policy remote --json``): the summary's keys, then these."""
        return {
            **self.summary.as_dict(),
            "policy": self.policy,
            "fallbacks": self.fallbacks,
            "warehouse_id": self.warehouse_id,
        }


def simulate_remote(
    instance: Instance,
    url: str,
    *,
    seed: int = 0,
    warehouse_id: str | None = None,
    api_key: str | None = None,
    trace_path: str | Path | None = None,
) -> RemoteRun:
    """One episode with the service at ``url`` deciding: the simulator's summary plus the fallback count."""
    wid = warehouse_id or re.sub(r"[^A-Za-z0-9._-]", "_", f"sim-{instance.name}-{instance.system}-{seed}")
    policy = RemotePolicy(url, wid, api_key=api_key)
    try:
        sim = Simulation(instance, policy, seed=seed, trace=trace_path is not None, observer=policy.observe)
        summary = sim.run()
        if trace_path is not None:
            sim.write_trace(trace_path)
    finally:
        policy.close()
    fell_back = [r.get("fallback_reason") not in (None, "", "FALLBACK_REASON_UNSPECIFIED") for r in policy.responses]
    served_by = {FALLBACK if fallback else policy.deciding for fallback in fell_back}
    return RemoteRun(
        summary=summary,
        policy="remote:" + ",".join(sorted(served_by)),
        fallbacks=sum(fell_back),
        warehouse_id=wid,
    )


class _Recorded(Exception):
    pass


def record_shift(policy_name: str, instance: Instance, seed: int, limit: int) -> tuple[dict[str, Any], list[dict]]:
    """A shift as a WMS would send it: the registration and the first ``limit`` assign bodies
    (the events since the last decision, and the decision's time), from an in-process run of
    ``policy_name``. Replayed against a service with that policy and a deadline that leaves no
    fallback, it is decided exactly as recorded (``bench/service_load.py``, ``locustfile.py``)."""
    from olsf.policies.registry import make_policy

    policy = make_policy(policy_name, system=instance.system)
    outbox = WmsOutbox(instance)
    bodies: list[dict[str, Any]] = []

    class Recorder:
        name = policy.name

        def reset(self, inst, s):
            policy.reset(inst, s)

        def decide(self, state, deadline=None):
            if len(bodies) >= limit:
                raise _Recorded
            bodies.append({"request_id": f"a{len(bodies)}", "events": outbox.take(), "now_s": state.now})
            return policy.decide(state)

    with contextlib.suppress(_Recorded):  # enough recorded
        Simulation(instance, Recorder(), seed=seed, observer=outbox.observe).run()
    return outbox.registration("reg"), bodies
