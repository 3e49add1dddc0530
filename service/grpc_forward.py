"""gRPC calls for a warehouse another live process owns go to that process (``--workers N``).

The REST proxy (``service/ownership.py``) forwards a request the kernel handed to the wrong
worker; a gRPC client picks its worker's port itself, and may pick any. So the servicer,
once the call is admitted (the API key checked from the metadata before anything is parsed,
the message no larger than the request limit: ``service/grpc_server.py``) and parsed, asks
whose warehouse it is, and when another process on this host owns it sends the call's bytes
on to that process's loopback gRPC port, as they came, with the caller's metadata (its API
key: the owner checks it again) and what is left of its deadline. The owner's answer goes
back unchanged: the response's bytes, or its status code, message and trailing metadata
(``olsf-code``, ``olsf-field``). The owner decides; this process parses one message and
builds none.

A call the owner did not answer (nobody listens at its address: killed, its lease not yet
run out; or past ``timeout_s``) is served here by the safe path, as a REST request is; a
mutating call carries its request_id, so one the owner did apply is answered from its
idempotency record. A call whose own deadline has passed is answered DEADLINE_EXCEEDED: its
client has stopped waiting.

One channel is kept per owner's address; a channel is closed only once no call is on it (one
retired, as owners come and go, is closed by its last call), never under a call in flight.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import grpc
from google.protobuf.message import Message
from pydantic import TypeAdapter, ValidationError

from olsf.service import schemas
from olsf.service.ownership import FORWARDED, OtherOwners, OwnerLeases

log = logging.getLogger("olsf.service")

_WAREHOUSE_ID = TypeAdapter(schemas.WarehouseId)

#: metadata the gRPC runtime sets on every call itself: the forward carries its own
_OWN_METADATA = ("user-agent", "grpc-")


class GrpcForwarder:
    """Sends a call for another process's warehouse to it; ``None``: serve it here."""

    def __init__(self, owners: OwnerLeases, *, timeout_s: float, max_message_bytes: int) -> None:
        self.owners = owners
        self.others = OtherOwners(owners)
        self.timeout_s = timeout_s
        self._options = [
            ("grpc.max_send_message_length", max_message_bytes),
            ("grpc.max_receive_message_length", 64 * 2**20),  # (as the server sends at most)
        ]
        self._channels: dict[str, _Channel] = {}  # owner's gRPC address -> its channel
        self._lock = threading.Lock()
        self.forwarded = 0  # calls answered by their owner (tests, metrics)
        self.served_for_owner = 0  # calls served here because their owner could not be reached

    def __call__(self, method: str, request: Message, context: grpc.ServicerContext) -> bytes | None:
        metadata = context.invocation_metadata() or ()
        if any(key == FORWARDED for key, _ in metadata):
            return None  # sent here by another process: never forwarded twice
        wid = self._warehouse_id(request)
        if wid is None:
            return None
        answered, owner = self.others.quick(wid)
        if not answered:
            try:
                owner = self.others.ask(wid)
            except self.owners.errors:  # the store is away: the service answers that (UNAVAILABLE)
                return None
        if owner is None or owner.grpc is None or not self.others.reachable(owner):
            return None
        remaining = context.time_remaining()
        timeout = self.timeout_s if remaining is None else min(remaining, self.timeout_s)
        passed = [(k, v) for k, v in metadata if not k.startswith(_OWN_METADATA)]
        try:
            with self._channel(owner.grpc) as channel:
                call: grpc.UnaryUnaryMultiCallable[bytes, bytes] = channel.unary_unary(method)  # raw bytes
                answer = call(
                    request.SerializeToString(), timeout=timeout, metadata=(*passed, (FORWARDED, owner.token))
                )
        except grpc.RpcError as exc:
            self._answer_error(exc, context, wid, owner.grpc)
            return None
        self.forwarded += 1
        return answer

    def _answer_error(self, exc: Any, context: grpc.ServicerContext, wid: str, address: str) -> None:
        """The owner's error passed on as it came (it raises); returns when the owner gave none."""
        trailing = tuple(exc.trailing_metadata() or ())
        if any(key == "olsf-code" for key, _ in trailing):  # the owner's answer (every error it gives has one)
            context.set_trailing_metadata(trailing)
            context.abort(exc.code(), exc.details())
        remaining = context.time_remaining()
        if exc.code() == grpc.StatusCode.DEADLINE_EXCEEDED and remaining is not None and remaining <= 0:
            context.abort(grpc.StatusCode.DEADLINE_EXCEEDED, "the call's deadline passed at the warehouse's owner")
        log.warning("the owner of a warehouse (%s) did not answer (%s): served here", address, exc.code())
        self.others.forget(wid)
        self.served_for_owner += 1

    @staticmethod
    def _warehouse_id(request: Message) -> str | None:
        """The call's warehouse (``None``: not a valid id, which the servicer here refuses)."""
        try:
            return _WAREHOUSE_ID.validate_python(getattr(request, "warehouse_id", None))
        except ValidationError:
            return None

    @contextmanager
    def _channel(self, address: str) -> Iterator[grpc.Channel]:
        """The channel to ``address``, held while a call is on it: a channel is closed only
        once no call is (a retired one by its last call)."""
        idle: list[grpc.Channel] = []
        with self._lock:
            held = self._channels.get(address)
            if held is None:
                if len(self._channels) >= MAX_CHANNELS:  # owners come and go (restarts): old ones are of no use
                    idle = self._retire()
                held = self._channels[address] = _Channel(grpc.insecure_channel(address, options=self._options))
            held.calls += 1
        _close(idle)
        try:
            yield held.channel
        finally:
            with self._lock:
                held.calls -= 1
                last = held.retired and held.calls == 0
            if last:
                held.channel.close()

    def _retire(self) -> list[grpc.Channel]:
        """Hand out none of the channels again (the lock held); returns those idle now, to be
        closed: the others are closed by the last call on each."""
        idle = []
        for held in self._channels.values():
            held.retired = True
            if held.calls == 0:
                idle.append(held.channel)
        self._channels.clear()
        return idle

    def close(self) -> None:
        """Close the channels: the idle ones now, the others once their calls end."""
        with self._lock:
            idle = self._retire()
        _close(idle)


#: channels kept to other processes; past it, the old ones are retired (owners come and go)
MAX_CHANNELS = 64


@dataclass(slots=True)
class _Channel:
    channel: grpc.Channel
    calls: int = 0  # forwarded calls in flight on it
    retired: bool = False  # handed out no more: closed by its last call


def _close(channels: list[grpc.Channel]) -> None:
    for channel in channels:
        channel.close()
