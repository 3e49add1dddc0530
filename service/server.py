"""Builds the service from its settings and serves REST and gRPC from one process."""

from __future__ import annotations

import asyncio
import logging
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from typing import TYPE_CHECKING

from olsf.service.decision_service import DecisionService
from olsf.service.errors import Unavailable
from olsf.service.fallback import default_factory, named_factory, registrable
from olsf.service.forward_link import ASGIApp, LinkServer
from olsf.service.ownership import FORWARD_TIMEOUT_S, handover
from olsf.service.prometheus import Metrics
from olsf.service.settings import Settings
from olsf.service.state_store import MemoryStore, RedisStore, Store

if TYPE_CHECKING:
    import uvicorn

log = logging.getLogger("olsf.service")


def build_store(settings: Settings) -> Store:
    if settings.redis_url:
        return RedisStore(settings.redis_url, ttl_s=settings.idempotency_ttl_s, owner_lease_s=settings.owner_lease_s)
    log.warning("no OLSF_REDIS_URL: warehouses live in this process only and are lost when it stops (not durable)")
    return MemoryStore(ttl_s=settings.idempotency_ttl_s)


def check_durable(settings: Settings, store: Store) -> None:
    """In production the store must keep what it acknowledged: a Redis without AOF loses every
    warehouse when it restarts (``store.durable`` is what Redis says of itself, read by ``ping``)."""
    if settings.env == "production" and not store.durable:
        raise Unavailable(
            "OLSF_ENV=production needs a durable store: the Redis at OLSF_REDIS_URL runs without AOF "
            "(INFO persistence: aof_enabled:0), so a restart would lose every warehouse; run it with "
            "appendonly yes (as docker-compose.yml does), or set OLSF_ENV=dev"
        )


def build_service(
    settings: Settings, *, store: Store | None = None, policy_factory=None, recover: bool = True
) -> DecisionService:
    service = DecisionService(
        store or build_store(settings),
        policy_factory or default_factory(settings),
        policy_name=settings.policy,
        deadline_ms=settings.deadline_ms,
        metrics=Metrics(),
        concurrent_decisions=settings.concurrent_decisions,
        snapshot_every=settings.snapshot_every,
        chosen=(named_factory(settings), registrable(settings)),
    )
    if recover:
        recover_warehouses(service)
    return service


def recover_warehouses(service: DecisionService) -> int:
    """Rebuild the stored warehouses this process is to serve: every one with an in-process
    store; over Redis, those no other live process owns (service/ownership.py)."""
    owners = service.store.owners
    return service.recover(None if owners is None else owners.held_elsewhere)


def check_policy(settings: Settings) -> None:
    """The configured policy builds for both systems, or the service does not start: a
    service whose models are missing would answer every decision with C-SGH, silently."""
    from olsf.policies.registry import PolicyOptions, check_name, make_policy

    check_name(settings.policy, where="policy (OLSF_POLICY)")
    options = PolicyOptions(model_store=settings.model_store, intra_op_threads=settings.intra_op_threads)
    for system in ("hai", "exotec"):
        try:
            make_policy(settings.policy, options, system=system)
        except Exception as exc:
            raise PolicyUnavailable(
                f"policy {settings.policy} cannot be built for {system} from the model store {settings.model_store} "
                f"({exc}); set OLSF_MODEL_STORE to the store, or choose another policy (--policy csgh)"
            ) from None


class PolicyUnavailable(Exception):
    pass


def api_key(settings: Settings) -> str | None:
    return (
        settings.api_key.get_secret_value()
        if settings.api_key is not None and settings.api_key.get_secret_value()
        else None
    )


def bind_socket(host: str, port: int) -> socket.socket:
    """A listening TCP socket on ``host:port`` (IPv4 or IPv6, as the host resolves)."""
    family, kind, proto, _, address = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)[0]
    sock = socket.socket(family, kind, proto)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # TIME_WAIT only, not a live listener
        sock.bind(address)
        sock.listen(2048)
    except OSError:
        sock.close()
        raise
    sock.set_inheritable(True)
    return sock


def owned_app(app: ASGIApp, service: DecisionService, settings: Settings) -> tuple[ASGIApp, LinkServer | None]:
    """The REST app behind the owner proxy (service/ownership.py), and the link on a loopback
    socket where the other processes forward to this one (service/forward_link.py), its
    address advertised in this process's owner leases; the app as it is and no link where
    the store has no owners (in-process store)."""
    from olsf.service.ownership import OwnerProxy

    owners = service.store.owners
    if owners is None:
        return app, None
    link = LinkServer(app, bind_socket("127.0.0.1", 0), max_body_bytes=settings.max_request_bytes)
    owners.address = link.address
    proxy = OwnerProxy(app, owners, max_body_bytes=settings.max_request_bytes, timeout_s=FORWARD_TIMEOUT_S)
    return proxy, link


async def serve_rest(server: uvicorn.Server, sockets: list[socket.socket], link: LinkServer | None) -> None:
    """Serve REST on ``sockets`` and forwarded requests on ``link`` until ``server`` stops;
    the link stops after it, once the requests forwarded meanwhile are answered."""
    if link is not None:
        await link.start()
    try:
        await server.serve(sockets=sockets)
    finally:
        if link is not None:
            await link.close()


def _child_env(settings: Settings) -> dict[str, str]:
    """The settings as the OLSF_* variables a worker process reads them from."""
    env = dict(os.environ)
    for name, value in settings.model_dump().items():
        if hasattr(value, "get_secret_value"):
            value = value.get_secret_value()
        key = f"OLSF_{name.upper()}"
        if value is None:
            env.pop(key, None)
        else:
            env[key] = str(value)
    return env


#: a worker killed after running this long is started again; one killed sooner (a crash at
#: start) stops the service, as a worker that exits with an error does
RESPAWN_AFTER_S = 10.0


def supervise(settings: Settings) -> int:
    """``--workers N``: N service processes over one Redis, sharing the REST socket (the
    kernel hands each connection to one of them); worker ``i`` serves gRPC on
    ``grpc_port + i``. Ends when interrupted (passed on to the workers) or when a worker
    fails (the others are stopped); a worker killed by a signal once running is started
    again instead. Returns the exit code."""
    logging.basicConfig(level=settings.log_level.upper(), format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    check_policy(settings)
    store = build_store(settings)
    store.ping()  # fails the start here, once, not in N workers
    check_durable(settings, store)
    try:
        rest_socket = bind_socket(settings.host, settings.port)
    except OSError as exc:
        raise OSError(f"cannot listen for REST on {settings.host}:{settings.port}: {exc.strerror or exc}") from None
    fd = rest_socket.fileno()
    env = _child_env(settings)

    def start(i: int) -> subprocess.Popen:
        return subprocess.Popen(
            [sys.executable, "-m", "olsf.cli", "serve", "--worker-index", str(i), "--rest-fd", str(fd)],
            pass_fds=[fd],
            env=env,
        )

    workers = [start(i) for i in range(settings.workers)]
    started = [time.monotonic()] * settings.workers
    log.info("%d workers, REST on %s:%d", settings.workers, settings.host, rest_socket.getsockname()[1])
    stopping = threading.Event()

    def stop(signum, frame):
        stopping.set()
        for w in workers:
            if w.poll() is None:
                w.send_signal(signal.SIGTERM)

    previous = {sig: signal.signal(sig, stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        code = 0
        while _running(workers):
            for i, w in enumerate(workers):
                if stopping.is_set() or w.poll() in (None, 0):
                    continue
                if w.returncode < 0 and time.monotonic() - started[i] > RESPAWN_AFTER_S:
                    # killed (kill -9, the OOM killer): its warehouses pass to the others within
                    # the owner lease (service/ownership.py); a new worker takes its place
                    log.error("worker %d was killed (signal %d): starting it again", i, -w.returncode)
                    workers[i], started[i] = start(i), time.monotonic()
                    continue
                log.error("a worker exited with %d: stopping the others", w.returncode)
                code = 1
                stop(None, None)
            _wait_for_an_exit(workers)
        return code
    finally:
        rest_socket.close()
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _running(workers: list[subprocess.Popen]) -> bool:
    """Whether a worker still runs, every one polled (so reaped once it exited): with one
    left unreaped, ``_wait_for_an_exit`` would find its exit again at once, and spin."""
    codes = [w.poll() for w in workers]
    return None in codes


def _wait_for_an_exit(workers: list[subprocess.Popen]) -> None:
    """Until a child exits, left for its ``Popen`` to reap (a signal's handler runs meanwhile):
    the supervisor spends no CPU while its workers run, where polling them 5 times a second
    cost half a millisecond of CPU a second."""
    try:
        exited = os.waitid(os.P_ALL, 0, os.WEXITED | os.WNOWAIT)
    except ChildProcessError:  # none left
        return
    if exited is not None and exited.si_pid not in {w.pid for w in workers}:
        os.waitpid(exited.si_pid, 0)  # not a worker: reaped here, or it would be found again at once


def serve(settings: Settings, *, worker: int | None = None, rest_fd: int | None = None) -> None:
    """Run until interrupted: REST on ``settings.port``, gRPC on ``settings.grpc_port``
    (a worker of ``supervise``: on the socket it was handed, gRPC on ``grpc_port + worker``)."""
    import uvicorn

    from olsf.service.grpc_server import start_grpc
    from olsf.service.rest import create_app

    logging.basicConfig(level=settings.log_level.upper(), format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    check_policy(settings)
    service = build_service(settings, recover=False)
    service.store.ping()  # an unreachable store stops the start here (exit 1), not in the background
    check_durable(settings, service.store)
    # the owner proxy's socket and gRPC's loopback port first: a warehouse claimed from the
    # first request on (recovery's included) is claimed with the addresses the other
    # processes forward to
    app, link = owned_app(
        create_app(service, api_key(settings), max_body_bytes=settings.max_request_bytes), service, settings
    )
    grpc_port = settings.grpc_port + worker if worker and settings.grpc_port else settings.grpc_port
    grpc_server, grpc_port = start_grpc(
        service,
        settings.host,
        grpc_port,
        api_key=api_key(settings),
        workers=settings.grpc_workers,
        max_request_bytes=settings.max_request_bytes,
    )
    # recovery in the background: /healthz answers at once, /readyz once it is done, and a
    # request for a warehouse not yet rebuilt rebuilds that one first
    threading.Thread(target=recover_warehouses, args=(service,), name="olsf-recovery", daemon=True).start()
    try:  # bound here, so that a taken port is an OSError (exit 1) and not uvicorn's own exit 3
        rest_socket = bind_socket(settings.host, settings.port) if rest_fd is None else socket.socket(fileno=rest_fd)
    except OSError as exc:
        grpc_server.stop(grace=0).wait()
        if link is not None:
            link.sock.close()
        raise OSError(f"cannot listen for REST on {settings.host}:{settings.port}: {exc.strerror or exc}") from None
    log.info(
        "gRPC on %s:%d, REST on %s:%d, policy %s",
        settings.host,
        grpc_port,
        settings.host,
        rest_socket.getsockname()[1],
        settings.policy,
    )
    config = uvicorn.Config(
        app,
        host=settings.host,
        port=settings.port,
        log_level=settings.log_level,
        access_log=False,
    )
    # uvicorn shuts down gracefully on SIGINT/SIGTERM, then raises the signal again for the
    # handler it found; make that one a no-op, so that gRPC is stopped too and the exit is clean.
    previous = {sig: signal.signal(sig, lambda signum, frame: None) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        asyncio.run(serve_rest(uvicorn.Server(config), [rest_socket], link))
    finally:
        grpc_server.stop(grace=2).wait()
        if service.store.owners is not None:  # drained: the other processes take its warehouses at once
            handover(service, service.store.owners)
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    log.info("stopped")
