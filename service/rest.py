"""REST transport: FastAPI routes that translate and delegate to :class:`DecisionService`.

The decision function is synchronous (it holds a warehouse's lock and runs the model);
each call runs in a worker thread, off the event loop.

One router per resource (the warehouses; health and metrics), the service injected into
every route as a dependency (``ServiceDep``, from the app's state), and what all routes
share declared once: authorisation and request counting as dependencies, the size limit
and the key check as middleware, the error bodies as exception handlers (``HANDLERS``).

The mutating operations (register, report, assign: every call a WMS makes while it runs)
are the exception: :class:`Mutations` answers them before the router, with the same checks
in the same order (``admitted``) and the same handlers, in one hand-over to a worker
thread per request. FastAPI's routing and dependency solving, and a thread for each sync
dependency, were most of the event loop's CPU per assign (2.1-2.4 ms of it, 0.5-0.7 ms
now: ``bench/rest_overhead.py``). Their routes are in the router for the OpenAPI document
and a 405's Allow header only.
"""

from __future__ import annotations

import hmac
import logging
import time
from collections.abc import Callable
from functools import partial
from typing import Annotated, Any

from anyio import to_thread
from fastapi import APIRouter, Depends, FastAPI, Path, Query, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import HTMLResponse, JSONResponse, PlainTextResponse, Response
from fastapi.security import APIKeyHeader
from pydantic import BaseModel, TypeAdapter, ValidationError
from starlette.convertors import StringConvertor, register_url_convertor
from starlette.exceptions import HTTPException
from starlette.routing import Match, Route

from olsf.service import live_view, schemas
from olsf.service.decision_service import DecisionService
from olsf.service.errors import ServiceError, Unauthenticated
from olsf.service.large_requests import collector_paused
from olsf.service.prometheus import CONTENT_TYPE

log = logging.getLogger("olsf.service")
TRANSPORT = "rest"
MAX_BODY_BYTES = schemas.MAX_REQUEST_BYTES
ERRORS: dict[int | str, dict[str, Any]] = {
    400: {"model": schemas.ErrorBody, "description": "the body cannot be read (say, not UTF-8)"},
    401: {"model": schemas.ErrorBody, "description": "an API key is set and the call lacks it"},
    404: {"model": schemas.ErrorBody, "description": "no such warehouse"},
    409: {"model": schemas.ErrorBody, "description": "contradicts the warehouse's state, or a reused request_id"},
    413: {"model": schemas.ErrorBody, "description": "the body is larger than the limit"},
    422: {"model": schemas.ErrorBody, "description": "the body breaks a rule of the schema"},
    500: {"model": schemas.ErrorBody, "description": "a bug; the request may be retried with the same request_id"},
    503: {"model": schemas.ErrorBody, "description": "the store cannot be reached; nothing changed"},
}
READ_ERRORS: dict[int | str, dict[str, Any]] = {k: ERRORS[k] for k in (404, 422, 500, 503)}


class WarehouseIdConvertor(StringConvertor):
    """A path segment without ':', so ``/v1/warehouses/w:assign`` is only ever the assign
    route (a PUT there is a 405, not a registration of warehouse ``w:assign``)."""

    regex = "[^/:]+"


register_url_convertor("wid", WarehouseIdConvertor())
WAREHOUSE = "/v1/warehouses/{warehouse_id:wid}"

WarehouseIdParam = Annotated[schemas.WarehouseId, Path(description="the warehouse's id (letters, digits, . _ -)")]


API_KEY = APIKeyHeader(
    name="X-API-Key", auto_error=False, description="required on every mutating call when the service has a key"
)


def _error(status: int, code: str, message: str, field: str | None) -> JSONResponse:
    return JSONResponse({"error": {"code": code, "message": message, "field": field}}, status_code=status)


def field_path(loc) -> str:
    """A pydantic error location as a JSON path (``events[3].order.lines[0].qty``).

    The body prefix and union tags are dropped.
    """
    parts = [p for p in loc if p not in ("body", "path", "query", "header")]
    out = ""
    for k, part in enumerate(parts):
        if isinstance(part, int):
            out += f"[{part}]"
        elif k > 0 and isinstance(parts[k - 1], int) and part in schemas.EVENT_TYPES:
            continue  # the discriminated union's tag
        else:
            out += f".{part}" if out else str(part)
    return out


def _json(model) -> Response:
    """The model as JSON, serialised once (FastAPI would validate it against response_model again)."""
    return Response(model.model_dump_json(), media_type="application/json")


def key_matches(given: bytes | str | None, api_key: str) -> bool:
    if given is None:
        return False
    given = given.encode() if isinstance(given, str) else given
    return hmac.compare_digest(given, api_key.encode())


class KeyFirst:
    """Plain ASGI middleware: with an API key set, a mutating call without it is a 401
    before a byte of its body is read (nobody unauthenticated makes the service parse)."""

    MUTATING = frozenset({"PUT", "POST", "PATCH", "DELETE"})

    def __init__(self, app, api_key: str, on_reject=lambda: None):
        self.app, self.api_key, self.on_reject = app, api_key, on_reject

    async def __call__(self, scope, receive, send):
        if (
            scope["type"] == "http"
            and scope["method"] in self.MUTATING
            and not key_matches(dict(scope["headers"]).get(b"x-api-key"), self.api_key)
        ):
            self.on_reject()
            response = _error(401, "unauthenticated", "this call needs a valid X-API-Key header", None)
            return await response(scope, receive, send)
        return await self.app(scope, receive, send)


class BodyLimit:
    """Plain ASGI middleware: a body over ``limit`` bytes is a 413 before anything parses it
    (declared by Content-Length, or counted as a chunked body arrives)."""

    def __init__(self, app, limit: int, on_reject=lambda: None):
        self.app, self.limit, self.on_reject = app, limit, on_reject

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        length = dict(scope["headers"]).get(b"content-length")
        if length is not None and (not length.isdigit() or int(length) > self.limit):
            return await self._reject(scope, receive, send)
        if length is not None:
            return await self.app(scope, receive, send)
        messages, size = [], 0  # chunked: read it all (FastAPI would too), then hand it on
        while True:
            message = await receive()
            messages.append(message)
            size += len(message.get("body", b""))
            if size > self.limit:
                return await self._reject(scope, receive, send)
            if message["type"] != "http.request" or not message.get("more_body"):
                break

        async def replay():
            return messages.pop(0) if messages else await receive()

        return await self.app(scope, replay, send)

    async def _reject(self, scope, receive, send):
        self.on_reject()
        response = _error(413, "validation_error", f"the body is larger than {self.limit} bytes", None)
        await response(scope, receive, send)


class Mutations:
    """Plain ASGI middleware that answers the mutating operations (register, report, assign:
    the service's hot path) itself, inside ``KeyFirst`` and ``BodyLimit``, without FastAPI's
    router and dependency solving, which cost the event loop more CPU per assign than the
    rest of the REST path did (``bench/rest_overhead.py``). What a route's dependencies did
    is done here in the same order (``admitted``: the key, then the warehouse id, then the
    request counted); the body is parsed, the operation run and its answer serialised in one
    worker thread (``_answered``); errors go through the app's own handlers (``HANDLERS``).
    A request it does not match (another path, another method) goes on to the app."""

    def __init__(self, app):
        self.app = app
        self.routes = [(Route(path, _unreached, methods=[method]), answer) for method, path, answer in MUTATIONS]

    async def __call__(self, scope, receive, send):
        if scope["type"] == "http" and scope["method"] in ("PUT", "POST"):
            for route, answer in self.routes:
                match, child = route.matches(scope)  # the router's own matching: the same paths
                if match is Match.FULL:
                    return await self._answer(answer, {**scope, **child}, receive, send)
        return await self.app(scope, receive, send)

    @staticmethod
    async def _answer(answer, scope, receive, send):
        request = Request(scope, receive)
        try:
            response = await answer(request, scope["path_params"]["warehouse_id"])
        except Exception as exc:
            handler = handler_of(exc)
            if handler is _internal:  # Starlette's ServerErrorMiddleware answers it, and raises it on to the server
                raise
            response = await handler(request, exc)
        await response(scope, receive, send)


async def _unreached(request: Request) -> Response:
    raise RuntimeError("a mutating operation is answered by Mutations, never by its route")


WAREHOUSE_ID = TypeAdapter(schemas.WarehouseId)


async def admitted(request: Request, warehouse_id: str, operation: str) -> DecisionService:
    """What a mutating route's dependencies checked, in their order: the key (``authorized``),
    the warehouse id (a 422 naming ``warehouse_id``, as a path parameter's), then the request
    counted (``counted``); the service to run it."""
    await authorized(request, request.headers.get("x-api-key"))
    try:
        WAREHOUSE_ID.validate_python(warehouse_id)
    except ValidationError as exc:
        raise RequestValidationError(
            [{**e, "loc": ("path", "warehouse_id", *e["loc"])} for e in exc.errors(include_url=False)]
        ) from None
    service: DecisionService = request.app.state.service
    service.metrics.requests.labels(TRANSPORT, operation).inc()
    return service


async def _register(request: Request, warehouse_id: str) -> Response:
    service = await admitted(request, warehouse_id, "register")
    return await _answered(request, schemas.RegisterRequest, partial(service.register, warehouse_id))


async def _report(request: Request, warehouse_id: str) -> Response:
    service = await admitted(request, warehouse_id, "events")
    return await _answered(request, schemas.EventsRequest, partial(service.report, warehouse_id))


async def _assign(request: Request, warehouse_id: str) -> Response:
    service = await admitted(request, warehouse_id, "assign")

    def observe(response, seconds: float) -> None:
        policy = service.answered_by(warehouse_id, response)
        service.metrics.assign_duration.labels(TRANSPORT, policy).observe(seconds)

    return await _answered(request, schemas.AssignRequest, partial(service.assign, warehouse_id), observe)


def parse_body(model, raw: bytes):
    """``raw`` validated as ``model``; its errors as FastAPI's own (the body's fields, located
    under ``body``; bytes that are not UTF-8 a 400)."""
    try:
        raw.decode("utf-8")
    except UnicodeDecodeError:
        raise HTTPException(400, "the body cannot be read: it is not UTF-8") from None
    try:
        return model.model_validate_json(raw)
    except ValidationError as exc:
        raise RequestValidationError([{**e, "loc": ("body", *e["loc"])} for e in exc.errors()]) from None


async def _answered(
    request: Request,
    model,
    operation: Callable[[Any], BaseModel],
    timed: Callable[[BaseModel, float], None] | None = None,
) -> Response:
    """``operation`` on the request's body validated as ``model``, and its answer as JSON, all
    in one worker thread, off the event loop: one hand-over to a thread and back per request
    (each wakes the loop and a worker). ``timed`` gets the answer and its seconds from the
    body parsed to the answer serialised."""
    raw = await request.body()

    def answer() -> Response:
        with collector_paused():
            body = parse_body(model, raw)
        t0 = time.perf_counter()
        response = operation(body)
        out = _json(response)
        if timed is not None:
            timed(response, time.perf_counter() - t0)
        return out

    return await to_thread.run_sync(answer)


#: (method, path, answer) of the mutating operations (``Mutations``)
MUTATIONS = (
    ("PUT", WAREHOUSE, _register),
    ("POST", WAREHOUSE + "/events", _report),
    ("POST", WAREHOUSE + ":assign", _assign),
)


# ---------------------------------------------------------------- dependencies


async def get_service(request: Request) -> DecisionService:
    """The service the app was created for (``create_app``), injected into every route."""
    return request.app.state.service


ServiceDep = Annotated[DecisionService, Depends(get_service)]


async def authorized(request: Request, x_api_key: Annotated[str | None, Depends(API_KEY)] = None) -> None:
    """A mutating call carries the app's API key, when it has one (``KeyFirst`` has already
    refused a call without it; this is the operation's declared security, and a second check)."""
    api_key = request.app.state.api_key
    if api_key is not None and not key_matches(x_api_key, api_key):
        raise Unauthenticated("this call needs a valid X-API-Key header")


async def view_authorized(
    warehouse_id: WarehouseIdParam,
    request: Request,
    x_api_key: Annotated[str | None, Depends(API_KEY)] = None,
    key: Annotated[str | None, Query(description="the API key, for a browser that cannot send the header")] = None,
) -> None:
    """The live view: the key in the header, or as ``?key=`` for a browser that cannot send one
    (after the warehouse id passed validation: a bad id is a 422, as for any route)."""
    api_key = request.app.state.api_key
    if api_key is not None and not (key_matches(x_api_key, api_key) or key_matches(key, api_key)):
        raise Unauthenticated("the view needs a valid X-API-Key header or ?key=")


def counted(operation: str) -> Any:
    """The dependency that counts a request as ``operation`` (the requests metric's label),
    once the route's dependencies before it (its authorisation) and its warehouse id passed."""

    async def count(warehouse_id: WarehouseIdParam, service: ServiceDep) -> None:
        service.metrics.requests.labels(TRANSPORT, operation).inc()

    return Depends(count)


AUTH = Depends(authorized)


# ---------------------------------------------------------------- routes: warehouses


def warehouses_router(api_key: str | None) -> APIRouter:
    """The summary and the live view; register, report and assign (mutating: the key when
    there is one) for the OpenAPI document, answered by ``Mutations``."""
    router = APIRouter()

    # The mutating operations are answered by ``Mutations`` (below), before this router;
    # ``_documented`` gives them to the OpenAPI document with their body models.
    for operation in DOCUMENTED:
        _documented(router, *operation)

    @router.get(
        WAREHOUSE, response_model=schemas.WarehouseSummary, responses=READ_ERRORS, dependencies=[counted("summary")]
    )
    async def summary(warehouse_id: WarehouseIdParam, service: ServiceDep):
        return await to_thread.run_sync(service.summary, warehouse_id)

    @router.get(
        WAREHOUSE + "/view",
        responses={
            200: {"content": {"text/html": {"schema": {"type": "string"}}}, "description": "the replay page"},
            401: ERRORS[401],
            **READ_ERRORS,
        },
        openapi_extra={"security": [{"APIKeyHeader": []}]} if api_key is not None else None,
        dependencies=[Depends(view_authorized), counted("view")],
    )
    async def view(warehouse_id: WarehouseIdParam, service: ServiceDep):
        """The shift so far as a replay page that reloads itself (viewer/replay.py): robots, totes, charts."""
        return HTMLResponse(await to_thread.run_sync(service.view, warehouse_id), headers=live_view.headers())

    return router


#: (method, path, name, body model, response model, summary) of the mutating operations
DOCUMENTED = (
    (
        "PUT",
        WAREHOUSE,
        "register",
        schemas.RegisterRequest,
        schemas.RegisterResponse,
        "Register a warehouse, or replace it: layout, models, robots, totes, and the orders known so far.",
    ),
    (
        "POST",
        WAREHOUSE + "/events",
        "report",
        schemas.EventsRequest,
        schemas.EventsResponse,
        "Report what happened, in order; all or nothing.",
    ),
    (
        "POST",
        WAREHOUSE + ":assign",
        "assign",
        schemas.AssignRequest,
        schemas.AssignResponse,
        "Apply the events given, then decide: orders to open, tote moves, robot plans.",
    ),
)


def _documented(router: APIRouter, method: str, path: str, name: str, body_model, response_model, summary: str) -> None:
    """The operation as the OpenAPI document gives it, its body as ``body_model``. The
    ``Mutations`` middleware answers every request for it before the router sees one, so
    this route (the same models, validated on the event loop) is never reached; its
    method and path still give a 405 its Allow header."""

    async def endpoint(warehouse_id, body):
        raise RuntimeError(f"{method} {path} is answered by the Mutations middleware")

    endpoint.__annotations__ = {"warehouse_id": WarehouseIdParam, "body": body_model}
    endpoint.__doc__ = summary
    router.add_api_route(
        path,
        endpoint,
        methods=[method],
        name=name,
        response_model=response_model,
        responses=ERRORS,
        dependencies=[AUTH],
    )


# ---------------------------------------------------------------- routes: health and metrics


health_router = APIRouter()


@health_router.get("/healthz")
async def healthz():
    """The process is up."""
    return {"status": "ok"}


@health_router.get("/readyz", responses={503: {"model": schemas.ErrorBody}})
async def readyz(service: ServiceDep):
    """Recovered and the store answers."""
    if not service.ready:
        return _error(503, "unavailable", "recovering warehouses from the store", None)
    await to_thread.run_sync(service.store.ping)
    return {"status": "ready", "warehouses": len(service.warehouses), "durable": service.store.durable}


@health_router.get("/metrics", response_class=PlainTextResponse)
async def prometheus(service: ServiceDep):
    """Prometheus metrics, in its text exposition format (docs/service.md)."""
    return Response(service.metrics.exposition(), media_type=CONTENT_TYPE)


# ---------------------------------------------------------------- errors, once for every route


def _count_error(request: Request, code: str) -> None:
    request.app.state.service.metrics.errors.labels(TRANSPORT, code).inc()


async def _service_error(request: Request, exc: Exception):
    assert isinstance(exc, ServiceError)  # the handler of ServiceError (create_app)
    _count_error(request, exc.code)
    if exc.http_status >= 500:
        log.error("%s %s: %s", request.method, request.url.path, exc.message)
    return _error(exc.http_status, exc.code, exc.message, exc.field)


async def _http(request: Request, exc: Exception):  # routing's 404/405, Starlette's 400: the same shape
    assert isinstance(exc, HTTPException)  # the handler of HTTPException (create_app)
    codes = {400: "validation_error", 404: "not_found", 405: "method_not_allowed"}
    code = codes.get(exc.status_code, "http_error")
    _count_error(request, code)
    message = {404: f"no route {request.url.path}", 405: f"{request.method} is not allowed on {request.url.path}"}
    response = _error(exc.status_code, code, message.get(exc.status_code, str(exc.detail)), None)
    for name, value in (exc.headers or {}).items():
        response.headers[name] = value
    if exc.status_code == 405:  # every method of the path, not only the first route's
        allowed = {
            m
            for route in _routes(request.app.routes)
            if getattr(route, "methods", None) and route.path_regex.fullmatch(request.url.path)
            for m in route.methods
        }
        response.headers["allow"] = ", ".join(sorted(allowed))
    return response


def _routes(routes: list) -> list:
    """Every route, those of the included routers too (FastAPI keeps an included router as one
    entry, its routes under ``original_router``; the routers have no prefix)."""
    out = []
    for route in routes:
        nested = getattr(route, "original_router", None)
        out += _routes(nested.routes) if nested is not None else [route]
    return out


async def _invalid(request: Request, exc: Exception):
    assert isinstance(exc, RequestValidationError)  # the handler of RequestValidationError (create_app)
    _count_error(request, "validation_error")
    first = exc.errors()[0]
    field = field_path(first.get("loc", ())) or None
    message = first.get("msg", "invalid request")
    if first.get("type") == "json_invalid":
        message = "the body is not valid JSON"
    return _error(422, "validation_error", f"{field}: {message}" if field else message, field)


async def _internal(request: Request, exc: Exception):
    _count_error(request, "internal")
    log.exception("%s %s failed", request.method, request.url.path)
    return _error(500, "internal", "internal error; the request may be retried with the same request_id", None)


#: the error handlers of every route and of ``Mutations``, by the exception they answer
HANDLERS = {
    ServiceError: _service_error,
    HTTPException: _http,
    RequestValidationError: _invalid,
    Exception: _internal,
}


def handler_of(exc: Exception):
    """The handler of ``exc``: that of its nearest class in ``HANDLERS``, as Starlette looks one up."""
    return next(HANDLERS[cls] for cls in type(exc).__mro__ if cls in HANDLERS)


# ---------------------------------------------------------------- the app


def create_app(
    service: DecisionService, api_key: str | None = None, *, max_body_bytes: int = MAX_BODY_BYTES
) -> FastAPI:
    """The REST app over ``service``: its routers, the service injected into them, the
    middleware and error handlers that every route shares."""
    app = FastAPI(
        title="OLSF decision service",
        version="1",
        description="Order-fulfillment decisions for tote-handling robot warehouses (docs/service.md).",
        servers=[{"url": "http://127.0.0.1:8080", "description": "olsf serve on its defaults"}],
        license_info={"name": "Apache-2.0", "identifier": "Apache-2.0"},
        generate_unique_id_function=lambda route: route.name,  # operationIds a generated client names its calls by
    )
    app.state.service, app.state.api_key = service, api_key
    metrics = service.metrics
    app.add_middleware(Mutations)  # added first, so innermost: after the key and the size are checked
    app.add_middleware(
        BodyLimit, limit=max_body_bytes, on_reject=lambda: metrics.errors.labels(TRANSPORT, "validation_error").inc()
    )
    if api_key is not None:  # added last, so outermost: the key is checked before the body is even sized
        app.add_middleware(
            KeyFirst, api_key=api_key, on_reject=lambda: metrics.errors.labels(TRANSPORT, "unauthenticated").inc()
        )
    for exc_class, handler in HANDLERS.items():
        app.add_exception_handler(exc_class, handler)
    app.include_router(warehouses_router(api_key))
    app.include_router(health_router)
    default_openapi = app.openapi

    def openapi():
        """The schema says what this deployment asks: without a key, no operation needs one;
        with a key, every mutating one does, and the reads say explicitly that they do not."""
        if app.openapi_schema is None:
            schema = default_openapi()
            for operations in schema["paths"].values():
                for operation in operations.values():
                    if api_key is None or "security" not in operation:
                        operation["security"] = []
            if api_key is None:
                schema.get("components", {}).pop("securitySchemes", None)
            components = schema.setdefault("components", {}).setdefault("schemas", {})
            schemas.publish_instance(components)
            schemas.describe(components)
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]  # FastAPI's documented way to extend the schema
    return app
