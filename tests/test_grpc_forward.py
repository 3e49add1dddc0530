"""The gRPC forwarder (service/grpc_forward.py) on its own: a call forwarded to its warehouse's
owner finishes on its channel while the owners of other warehouses come and go (each a channel
of its own, the old ones closed as the forwarder keeps their number bounded), and while the
forwarder is closed."""

from __future__ import annotations

import socket
import threading
from concurrent import futures

import grpc
import pytest
import redis
from redis_fixture import redis_url  # noqa: F401  (the fixture)
from service_helpers import free_port
from waiting import wait_until

from olsf.service.grpc_forward import GrpcForwarder
from olsf.service.ownership import Owner, OwnerLeases
from olsf.v1 import decision_pb2 as pb

METHOD = "/olsf.v1.DecisionService/GetWarehouse"


class Context:
    """The servicer's context of a call that came with no metadata and no deadline."""

    def invocation_metadata(self):
        return ()

    def time_remaining(self):
        return None

    def set_trailing_metadata(self, metadata):
        pass

    def abort(self, code, details):
        raise AssertionError(f"aborted: {code} {details}")


class SlowOwner:
    """A process's forwarded-call port whose answer waits until the test lets it go."""

    def __init__(self) -> None:
        self.entered, self.release = threading.Event(), threading.Event()
        self.server = grpc.server(futures.ThreadPoolExecutor(max_workers=2))
        handler = grpc.unary_unary_rpc_method_handler(self._answer)  # raw bytes in and out
        generic = grpc.method_handlers_generic_handler("olsf.v1.DecisionService", {"GetWarehouse": handler})
        self.server.add_generic_rpc_handlers((generic,))
        self.address = f"127.0.0.1:{self.server.add_insecure_port('127.0.0.1:0')}"
        self.server.start()

    def _answer(self, request: bytes, context) -> bytes:
        self.entered.set()
        self.release.wait()
        return b"the owner's answer"


@pytest.fixture
def leases(redis_url):  # noqa: F811
    r = redis.Redis.from_url(redis_url)
    r.flushdb()
    owners = OwnerLeases(r, prefix="t:", token="here", lease_s=30, errors=(redis.RedisError, OSError))
    yield r, owners
    owners.abandon()


def _owned_elsewhere(r, owners: OwnerLeases, wid: str, token: str, grpc_address: str) -> None:
    r.set(owners.key(wid), str(Owner(token, socket.gethostname(), None, grpc_address)))


@pytest.mark.parametrize("meanwhile", ["owners-change", "closed"])
def test_a_forwarded_call_in_flight_keeps_its_channel(leases, meanwhile):
    r, owners = leases
    owner = SlowOwner()
    forward = GrpcForwarder(owners, timeout_s=60, max_message_bytes=2**20)
    _owned_elsewhere(r, owners, "slow", "other", owner.address)
    got: dict[str, bytes | None] = {}
    call = threading.Thread(
        target=lambda: got.update(answer=forward(METHOD, pb.GetWarehouseRequest(warehouse_id="slow"), Context())),
        daemon=True,
    )
    try:
        call.start()
        wait_until(owner.entered.is_set, "the owner takes the call", alive=call.is_alive)
        if meanwhile == "owners-change":
            # other warehouses' owners at addresses nobody listens on (restarted processes): a
            # channel each, past the forwarder's bound, their calls served here
            for i in range(70):
                wid = f"w{i}"
                _owned_elsewhere(r, owners, wid, f"gone{i}", f"127.0.0.1:{free_port()}")
                assert forward(METHOD, pb.GetWarehouseRequest(warehouse_id=wid), Context()) is None
            assert forward.served_for_owner == 70
        else:
            forward.close()
    finally:
        owner.release.set()
    call.join()
    assert got["answer"] == b"the owner's answer" and forward.forwarded == 1
    forward.close()
    owner.server.stop(grace=0).wait()
