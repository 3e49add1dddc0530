"""gRPC transport: a servicer that translates and delegates to :class:`DecisionService`.

Requests become the same dicts REST receives and are validated by the same pydantic
models (a registration's instance by the same instance validator, in the service); errors
map to canonical codes, with the field in the message and in the ``olsf-field`` trailing
metadata. Health (``grpc.health.v1``) and reflection are on.

With an API key set, :class:`KeyFirst` (a server interceptor) answers a keyless mutating
call UNAUTHENTICATED from its metadata alone, before its message is parsed, and no message
larger than the request limit (``schemas.MAX_REQUEST_BYTES``) is taken in at all: nobody
unauthenticated makes the service build a message.

With several processes over one Redis (``--workers N``), a call for a warehouse another
live process owns is forwarded to it, once admitted and parsed (``service/grpc_forward.py``);
every process listens for those on a loopback port of its own, advertised in its owner leases.
"""

from __future__ import annotations

import hmac
import logging
import time
from concurrent import futures

import grpc
from google.protobuf.message import DecodeError, Message
from grpc_health.v1 import health, health_pb2, health_pb2_grpc
from grpc_reflection.v1alpha import reflection
from pydantic import TypeAdapter, ValidationError

from olsf.service import protos, schemas
from olsf.service.decision_service import DecisionService
from olsf.service.errors import ServiceError
from olsf.service.grpc_forward import GrpcForwarder
from olsf.service.ownership import FORWARD_TIMEOUT_S
from olsf.service.rest import field_path
from olsf.v1 import decision_pb2 as pb
from olsf.v1 import decision_pb2_grpc as pb_grpc

log = logging.getLogger("olsf.service")
TRANSPORT = "grpc"
SERVICE_NAME = pb.DESCRIPTOR.services_by_name["DecisionService"].full_name
CODES = {
    "validation_error": grpc.StatusCode.INVALID_ARGUMENT,
    "not_found": grpc.StatusCode.NOT_FOUND,
    "conflict": grpc.StatusCode.FAILED_PRECONDITION,
    "unauthenticated": grpc.StatusCode.UNAUTHENTICATED,
    "unavailable": grpc.StatusCode.UNAVAILABLE,
    "internal": grpc.StatusCode.INTERNAL,
}


class DecisionServicer(pb_grpc.DecisionServiceServicer):
    def __init__(self, service: DecisionService):
        self.service = service
        self.metrics = service.metrics

    def _call(self, context, operation: str, request, fn):
        self.metrics.requests.labels(TRANSPORT, operation).inc()
        try:
            if isinstance(request, Undecodable):
                raise _Abort("validation_error", f"the request is not a valid {request.message}: {request.error}", None)
            return fn()
        except ValidationError as exc:
            first = exc.errors()[0]
            field = field_path(first.get("loc", ())) or None
            self._abort(
                context,
                "validation_error",
                f"{field}: {first.get('msg')}" if field else first.get("msg", "invalid"),
                field,
            )
        except ServiceError as exc:
            self._abort(context, exc.code, exc.message, exc.field)
        except _Abort as exc:
            self._abort(context, exc.code, exc.message, exc.field)
        except Exception:
            log.exception("gRPC %s failed", operation)
            self._abort(
                context, "internal", "internal error; the request may be retried with the same request_id", None
            )

    def _abort(self, context, code: str, message: str, field: str | None):
        _abort(self.metrics, context, code, message, field)

    @staticmethod
    def _warehouse_id(msg) -> str:
        try:
            return _WAREHOUSE_ID.validate_python(msg.warehouse_id)
        except ValidationError as exc:
            raise _Abort("validation_error", f"warehouse_id: {exc.errors()[0]['msg']}", "warehouse_id") from None

    def RegisterWarehouse(self, request, context):
        def run():
            wid = self._warehouse_id(request)
            body = schemas.RegisterRequest.model_validate(protos.register_request(request))
            return protos.register_response(self.service.register(wid, body).model_dump(mode="json"))

        return self._call(context, "register", request, run)

    def ReportEvents(self, request, context):
        def run():
            wid = self._warehouse_id(request)
            body = schemas.EventsRequest.model_validate(protos.events_request(request))
            return protos.events_response(self.service.report(wid, body).model_dump(mode="json"))

        return self._call(context, "events", request, run)

    def Assign(self, request, context):
        def run():
            t0 = time.perf_counter()
            wid = self._warehouse_id(request)
            body = schemas.AssignRequest.model_validate(protos.events_request(request))
            response = self.service.assign(wid, body)
            out = protos.assign_response(response.model_dump(mode="json"))
            self.metrics.assign_duration.labels(TRANSPORT, self.service.answered_by(wid, response)).observe(
                time.perf_counter() - t0
            )
            return out

        return self._call(context, "assign", request, run)

    def GetWarehouse(self, request, context):
        def run():
            wid = self._warehouse_id(request)
            return protos.summary_response(self.service.summary(wid).model_dump(mode="json"))

        return self._call(context, "summary", request, run)


def _abort(metrics, context, code: str, message: str, field: str | None):
    metrics.errors.labels(TRANSPORT, code).inc()
    if field:
        context.set_trailing_metadata((("olsf-field", field), ("olsf-code", code)))
    else:
        context.set_trailing_metadata((("olsf-code", code),))
    context.abort(CODES[code], message)


#: the calls that change a warehouse: with a key set, none is parsed without it
MUTATING = frozenset(f"/{SERVICE_NAME}/{name}" for name in ("RegisterWarehouse", "ReportEvents", "Assign"))


class KeyFirst(grpc.ServerInterceptor):
    """With an API key set, a mutating call without it is answered UNAUTHENTICATED from its
    metadata, by a handler that has no deserializer: its message is never parsed."""

    def __init__(self, api_key: str, metrics):
        self.api_key, self.metrics = api_key.encode(), metrics

        def reject(raw: bytes, context):
            _abort(self.metrics, context, "unauthenticated", "this call needs a valid x-api-key metadata entry", None)

        self._reject: grpc.RpcMethodHandler[bytes, bytes] = grpc.unary_unary_rpc_method_handler(reject)  # bytes stay

    def intercept_service(self, continuation, handler_call_details):
        if handler_call_details.method in MUTATING:
            given = dict(handler_call_details.invocation_metadata or ()).get("x-api-key", "")
            given = given.encode() if isinstance(given, str) else given
            if not hmac.compare_digest(given, self.api_key):
                return self._reject
        return continuation(handler_call_details)


class Undecodable:
    """What the deserializer hands on for bytes that are not the message (answered INVALID_ARGUMENT, counted)."""

    def __init__(self, message: str, error: Exception):
        self.message, self.error = message, error


def _tolerant(cls):
    def parse(raw: bytes):
        try:
            return cls.FromString(raw)
        except DecodeError as exc:
            return Undecodable(cls.DESCRIPTOR.full_name, exc)

    return parse


#: rpc -> (request, response) message classes, as the generated ``add_..._to_server`` has them
RPCS: dict[str, tuple[type[Message], type[Message]]] = {
    "RegisterWarehouse": (pb.RegisterWarehouseRequest, pb.RegisterWarehouseResponse),
    "ReportEvents": (pb.ReportEventsRequest, pb.ReportEventsResponse),
    "Assign": (pb.AssignRequest, pb.AssignResponse),
    "GetWarehouse": (pb.GetWarehouseRequest, pb.WarehouseSummary),
}


def _routed(forwarder: GrpcForwarder, method: str, serve):
    """``serve`` for the calls this process owns; the others' answered by their owner."""

    def handle(request, context):
        if not isinstance(request, Undecodable):
            answer = forwarder(method, request, context)
            if answer is not None:
                return answer
        return serve(request, context)

    return handle


def _serializer(cls):
    def serialize(message) -> bytes:
        return message if isinstance(message, bytes) else cls.SerializeToString(message)  # (an owner's, as it came)

    return serialize


def add_servicer(servicer: DecisionServicer, server, forwarder: GrpcForwarder | None = None) -> None:
    """The generated registration, with deserializers that let bad bytes reach the servicer,
    and the calls for another process's warehouses forwarded to it (``forwarder``)."""
    handlers = {}
    for name, (req, resp) in RPCS.items():
        serve = getattr(servicer, name)
        if forwarder is not None:
            serve = _routed(forwarder, f"/{SERVICE_NAME}/{name}", serve)
        handlers[name] = grpc.unary_unary_rpc_method_handler(
            serve, request_deserializer=_tolerant(req), response_serializer=_serializer(resp)
        )
    server.add_generic_rpc_handlers((grpc.method_handlers_generic_handler(SERVICE_NAME, handlers),))
    server.add_registered_method_handlers(SERVICE_NAME, handlers)


class _Abort(Exception):
    def __init__(self, code: str, message: str, field: str | None):
        super().__init__(message)
        self.code, self.message, self.field = code, message, field


_WAREHOUSE_ID = TypeAdapter(schemas.WarehouseId)


def start_grpc(
    service: DecisionService,
    host: str,
    port: int,
    *,
    api_key: str | None = None,
    workers: int = 32,
    max_request_bytes: int = schemas.MAX_REQUEST_BYTES,
):
    """Start the gRPC server; returns it and the port it listens on (``port=0``: a free one).
    Where the store has owners (Redis), it also listens on a loopback port for the calls the
    other processes forward, advertised in the owner leases before the first call is served."""
    limit = max_request_bytes  # as REST's body limit; a larger message is refused before it is read in full
    server = grpc.server(
        futures.ThreadPoolExecutor(max_workers=workers, thread_name_prefix="olsf-grpc"),
        interceptors=[KeyFirst(api_key, service.metrics)] if api_key is not None else [],
        options=[
            ("grpc.max_receive_message_length", limit),
            ("grpc.max_send_message_length", 64 * 2**20),
            # gRPC sets SO_REUSEPORT by default, so a second server on a taken port would start
            # and share it (the kernel spreading new connections over both): a port is one service's
            ("grpc.so_reuseport", 0),
        ],
    )
    owners = service.store.owners
    forwarder = (
        None
        if owners is None
        else GrpcForwarder(owners, timeout_s=FORWARD_TIMEOUT_S, max_message_bytes=max_request_bytes)
    )
    add_servicer(DecisionServicer(service), server, forwarder)
    health_servicer = health.HealthServicer()
    health_pb2_grpc.add_HealthServicer_to_server(health_servicer, server)
    health_servicer.set("", health_pb2.HealthCheckResponse.SERVING)
    health_servicer.set(SERVICE_NAME, health_pb2.HealthCheckResponse.SERVING)
    reflection.enable_server_reflection((SERVICE_NAME, health.SERVICE_NAME, reflection.SERVICE_NAME), server)
    try:
        bound = server.add_insecure_port(f"{host}:{port}")
    except RuntimeError:  # grpcio raises where older releases returned 0
        bound = 0
    if bound == 0:
        raise OSError(f"cannot listen for gRPC on {host}:{port} (in use by another process?)")
    if owners is not None:
        internal = server.add_insecure_port("127.0.0.1:0")
        if internal == 0:
            raise OSError("cannot listen for forwarded gRPC calls on a loopback port")
        owners.grpc_address = f"127.0.0.1:{internal}"
    server.start()
    return server, bound
